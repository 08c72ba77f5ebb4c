"""Drawing: overlays on camera frames, the tracking panel, the demo's canvas, the gallery, and
the tables and plots of results."""
