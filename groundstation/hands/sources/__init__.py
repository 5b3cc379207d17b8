"""Input sources that produce hand frames (or DoF commands) for calibration and flight."""
