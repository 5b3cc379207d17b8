"""Experiment sessions: the reference paper's protocol (participants, conditions, repeated runs
in a counter-balanced order, a questionnaire) as a study file, a study folder that keeps every
trial's flight report, and the report that compares the conditions (``gs study``)."""
