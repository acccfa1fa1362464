"""Trial classifiers: detectors that name the failure kind of a whole trial (base.py)."""
