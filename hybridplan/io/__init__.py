"""Files in and out: maps, the map frame, shapes, memory checks, the scenario and its file, exports in metres,
and fast, all-or-nothing writing."""
