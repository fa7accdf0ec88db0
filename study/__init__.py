"""Study runner for immersive-explainability VR user studies.

Packages: ``study.nav`` (the 2-D lidar navigation world), ``study.protocol``
(the study as data), and, as they land, the policy, attribution, design,
server, recording and simulation packages.
"""

__version__ = "0.1.0"
