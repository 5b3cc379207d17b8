"""Operator hands: the frame type, the kinematic features, recordings and input sources."""
