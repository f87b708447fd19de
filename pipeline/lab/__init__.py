"""The virtual lab: a simulated rig, its sensors, actuator, table and digital controller,
writing a day of raw logs in the lab's format (``RAW_FORMAT.md``) with the truth."""
