"""Performance measurements behind ``skydodge bench``: each reports ratios against a peer
measured in the same run, never absolute timings in tests."""
