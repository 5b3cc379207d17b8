"""The fixed-rate control loop that wires input, leader, followers, safety and link; the pilots;
and the headless flight session with its report."""
