"""A sensor model fitted to the real chain: the detector and the tracker of the vision agent,
replaced by what they were measured to deliver, so that a million encounters can be flown.

The data flow mirrors the rest of ``perception/``: ``record.py`` flies the vision agent pixel
by pixel and keeps, every frame, what its chain estimated beside the truth; ``fit.py`` fits the
model's tables to those recordings; ``model.py`` is the model itself, an observer that reads
the truth and answers with the observation the chain would have given.
"""
