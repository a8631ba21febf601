"""The geomagnetic field: IGRF-14 through ppigrf, on the projected plane of the region."""

from geomagnav.field.grid import FieldGrid, GridBoundsError, GridSpec
from geomagnav.field.igrf import FieldElements, igrf_ned
from geomagnav.field.region import Region

__all__ = ["FieldElements", "FieldGrid", "GridBoundsError", "GridSpec", "Region", "igrf_ned"]
