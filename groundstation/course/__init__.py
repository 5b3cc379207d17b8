"""Gate courses: one YAML serves the SITL (collision ground truth) and gs (gate crossing and
collision accounting from telemetry)."""
