"""Closed-loop simulation of the true plant with the certified internal controller and the outer loop."""
