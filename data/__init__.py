"""Files the package ships: the G1 model, skeleton-family maps, mapping configs and the sample clip.

Use :func:`path` rather than building paths by hand, so that the files are found both in an editable
checkout and in an installed wheel.
"""

from importlib import resources
from pathlib import Path


def path(*parts: str) -> Path:
    """Return the on-disk path of a shipped data file, e.g. ``path("samples", "boxing_sample.bvh")``."""
    return Path(str(resources.files(__name__).joinpath(*parts)))
