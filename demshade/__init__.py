"""demshade: raytraced soft cast shadows over elevation models.

>>> import demshade
>>> shadow = demshade.shade(elevation, cellsize=(30.0, 30.0), azimuth=315, altitude=45)
"""

__version__ = "0.1.0"

from .api import QUALITY, shade, shade_file  # noqa: E402
from .errors import DemshadeError, DemshadeWarning, InputError, OutputError  # noqa: E402
from .sun import Sun  # noqa: E402

__all__ = ["shade", "shade_file", "Sun", "QUALITY", "DemshadeError", "DemshadeWarning",
           "InputError", "OutputError", "__version__"]
