"""Study runner for immersive-explainability VR user studies.

The packages, what each holds and which may import which: ARCHITECTURE.md at
the top of the repository (the import rule is ``tests/test_layers.py``'s table).
"""

__version__ = "0.1.0"
