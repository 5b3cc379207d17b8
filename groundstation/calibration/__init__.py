"""Personalised calibration: the imitation schedule, the fit, profiles and the runtime mapping."""
