"""Swarm control: the leader from DoF commands, onboard-style Reynolds followers, spread
control and the safety layer. Pure functions over ``(N, 3)`` arrays in the shared ENU frame."""
