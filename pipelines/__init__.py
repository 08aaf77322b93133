"""Named pipeline configurations (package data: `hybridplan._pipelines`)."""
