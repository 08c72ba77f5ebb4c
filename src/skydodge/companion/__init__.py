"""The avoider on a companion computer (video in, MAVLink out) and a simulated vehicle for it."""
