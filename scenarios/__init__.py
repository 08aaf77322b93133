"""Built-in scenarios (package data: `hybridplan._scenarios`)."""
