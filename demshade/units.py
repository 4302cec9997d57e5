"""Units of length: the elevation unit of a DEM and the linear unit of its CRS.

Elevations are turned into metres by a factor (``zscale``). When the user gives
none, it comes, as gdaldem, ArcGIS and WhiteboxTools take it, from

1. the band's unit metadata (GDAL's ``GetUnitType``: ``m``, ``ft``, ``US survey
   foot``, ...; a GeoTIFF with a compound CRS reports its vertical unit here);
2. the vertical axis of a compound CRS (``COMPD_CS[..., VERT_CS[..., UNIT[...]]]``);
3. the linear unit of a projected or engineering (``LOCAL_CS``) CRS: State Plane
   lidar in US survey feet has its elevations in feet too;
4. metres for a geographic CRS;
5. with no CRS the cells are taken as elevation units, so the factor is 1.

A band unit is matched against PROJ's table of length units (its names, ESRI's
aliases and PROJ's short names, as in ``proj.db``), plus GDAL's own spellings,
ignoring case, separators, periods and plurals. An unrecognised unit is never
taken as metres: :func:`elevation_unit` refuses it and asks for ``--zscale``.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass

from .errors import DemshadeWarning, InputError

_FT_US = 1200 / 3937

#: Length units: canonical name -> metres. PROJ's ``unit_of_measure`` table (type
#: length, not deprecated), PROJ 9; PROJ's decimetre (listed there with 0.01) is 0.1.
VERTICAL_UNITS = {
    "millimetre": 0.001, "centimetre": 0.01, "decimetre": 0.1, "metre": 1.0,
    "kilometre": 1000.0, "German legal metre": 1.0000135965,
    "inch": 0.0254, "US survey inch": 0.025400050800101,
    "foot": 0.3048, "US survey foot": _FT_US,
    "Clarke's foot": 0.3047972654, "Indian foot": 0.30479951024814694,
    "Indian foot (1937)": 0.30479841, "Indian foot (1962)": 0.3047996,
    "Indian foot (1975)": 0.3047995, "Gold Coast foot": 0.3047997101815088,
    "British foot (Sears 1922)": 0.3047994715386762,
    "British foot (Sears 1922 truncated)": 0.30479933333333337,
    "British foot (Benoit 1895 A)": 0.3047997333333333,
    "British foot (Benoit 1895 B)": 0.30479973476327077,
    "British foot (1865)": 0.30480083333333335, "British foot (1936)": 0.3048007491,
    "yard": 0.9144, "US survey yard": 0.914401828803658, "Clarke's yard": 0.9143917962,
    "Indian yard": 0.9143985307444408, "Indian yard (1937)": 0.91439523,
    "Indian yard (1962)": 0.9143988, "Indian yard (1975)": 0.9143985,
    "British yard (Sears 1922)": 0.9143984146160287,
    "British yard (Sears 1922 truncated)": 0.914398,
    "British yard (Benoit 1895 A)": 0.9143992, "British yard (Benoit 1895 B)": 0.9143992042898124,
    "fathom": 1.8288,
    "link": 0.201168, "US survey link": 0.2011684023368047, "Clarke's link": 0.201166195164,
    "British link (Sears 1922)": 0.2011676512155263,
    "British link (Sears 1922 truncated)": 0.20116756,
    "British link (Benoit 1895 A)": 0.201167824, "British link (Benoit 1895 B)": 0.2011678249437587,
    "chain": 20.1168, "US survey chain": 20.11684023368047, "Clarke's chain": 20.1166195164,
    "Indian chain": 20.11669506, "British chain (Sears 1922)": 20.116765121552632,
    "British chain (Sears 1922 truncated)": 20.116756,
    "British chain (Benoit 1895 A)": 20.1167824, "British chain (Benoit 1895 B)": 20.116782494375872,
    "US survey rod": 5.029210058420117,
    "Statute mile": 1609.344, "US survey mile": 1609.3472186944375, "nautical mile": 1852.0,
}

#: Other spellings -> canonical name: PROJ's short names (``+units=``), ESRI's aliases
#: (``proj.db`` alias_name), GDAL's ``SRS_UL_*`` names and common band-unit spellings.
_ALIASES = {
    # PROJ short names
    "mm": "millimetre", "cm": "centimetre", "dm": "decimetre", "m": "metre", "km": "kilometre",
    "in": "inch", "us-in": "US survey inch", "ft": "foot", "us-ft": "US survey foot",
    "ind-ft": "Indian foot (1937)", "yd": "yard", "us-yd": "US survey yard",
    "ind-yd": "Indian yard (1937)", "fath": "fathom", "ch": "chain", "us-ch": "US survey chain",
    "ind-ch": "Indian chain", "mi": "Statute mile", "us-mi": "US survey mile",
    "kmi": "nautical mile",
    # ESRI
    "Millimeter": "millimetre", "Centimeter": "centimetre", "Meter": "metre",
    "Kilometer": "kilometre", "Foot": "foot", "Foot_US": "US survey foot",
    "Foot_Clarke": "Clarke's foot", "Fathom": "fathom", "Nautical_Mile": "nautical mile",
    "Meter_German": "German legal metre", "Chain_US": "US survey chain",
    "Link_US": "US survey link", "Mile_US": "US survey mile", "Yard_Clarke": "Clarke's yard",
    "Chain_Clarke": "Clarke's chain", "Link_Clarke": "Clarke's link",
    "Yard_Sears": "British yard (Sears 1922)", "Foot_Sears": "British foot (Sears 1922)",
    "Chain_Sears": "British chain (Sears 1922)", "Link_Sears": "British link (Sears 1922)",
    "Yard_Benoit_1895_A": "British yard (Benoit 1895 A)",
    "Foot_Benoit_1895_A": "British foot (Benoit 1895 A)",
    "Chain_Benoit_1895_A": "British chain (Benoit 1895 A)",
    "Link_Benoit_1895_A": "British link (Benoit 1895 A)",
    "Yard_Benoit_1895_B": "British yard (Benoit 1895 B)",
    "Foot_Benoit_1895_B": "British foot (Benoit 1895 B)",
    "Chain_Benoit_1895_B": "British chain (Benoit 1895 B)",
    "Link_Benoit_1895_B": "British link (Benoit 1895 B)",
    "Foot_1865": "British foot (1865)", "Foot_Indian": "Indian foot",
    "Foot_Indian_1937": "Indian foot (1937)", "Foot_Indian_1962": "Indian foot (1962)",
    "Foot_Indian_1975": "Indian foot (1975)", "Yard_Indian": "Indian yard",
    "Yard_Indian_1937": "Indian yard (1937)", "Yard_Indian_1962": "Indian yard (1962)",
    "Yard_Indian_1975": "Indian yard (1975)", "Statute_Mile": "Statute mile",
    "Foot_Gold_Coast": "Gold Coast foot", "Foot_British_1936": "British foot (1936)",
    "Yard": "yard", "Chain": "chain", "Link": "link",
    "Yard_Sears_1922_Truncated": "British yard (Sears 1922 truncated)",
    "Foot_Sears_1922_Truncated": "British foot (Sears 1922 truncated)",
    "Chain_Sears_1922_Truncated": "British chain (Sears 1922 truncated)",
    "Link_Sears_1922_Truncated": "British link (Sears 1922 truncated)",
    # GDAL (ogr_srs_api.h SRS_UL_*) and common band-unit spellings
    "Foot (International)": "foot", "international foot": "foot", "ftUS": "US survey foot",
    "usft": "US survey foot", "US foot": "US survey foot", "Rod": "US survey rod",
    "Nautical Mile (International)": "nautical mile", "Inch (International)": "inch",
    "Yard (International)": "yard", "Statute Mile (International)": "Statute mile",
    "Fathom (International)": "fathom", "Chain (International)": "chain",
    "Link (International)": "link", "Statute Mile (US Survey)": "US survey mile",
    "international yard": "yard", "international inch": "inch", "mile": "Statute mile",
}

#: Words that may be written in the plural, or spelled the American way.
_WORDS = {"feet": "foot", "inches": "inch", "meter": "metre", "millimeter": "millimetre",
          "centimeter": "centimetre", "decimeter": "decimetre", "kilometer": "kilometre"}
_PLURAL = {"metre", "millimetre", "centimetre", "decimetre", "kilometre", "yard", "mile",
           "fathom", "link", "chain", "rod"}


def unit_key(name: str) -> tuple[str, ...]:
    """A unit name reduced to its words: lower case, without separators (space, ``_``,
    ``-``, ``/``, brackets, commas), periods, possessives or plurals, in sorted order
    (``ft_US``, ``US-ft`` and ``ft (US)`` are one key; so are ``Foot_US`` and ``US foot``)."""
    s = name.strip().lower().replace("'s", "").replace("'", "").replace(".", "")
    words = []
    for w in re.split(r"[\s_\-/(),\[\]]+", s):
        if not w:
            continue
        w = _WORDS.get(w, w)
        if w.endswith("s") and _WORDS.get(w[:-1], w[:-1]) in _PLURAL:
            w = _WORDS.get(w[:-1], w[:-1])
        words.append(w)
    return tuple(sorted(words))


_TABLE: dict[tuple[str, ...], str] = {}
for _name in VERTICAL_UNITS:
    _TABLE[unit_key(_name)] = _name
for _alias, _name in _ALIASES.items():
    _TABLE.setdefault(unit_key(_alias), _name)


def lookup_unit(name: str | None) -> tuple[str, float] | None:
    """``(canonical name, metres per unit)`` for a length unit's name, or None."""
    if not name or not name.strip():
        return None
    canonical = _TABLE.get(unit_key(name))
    return None if canonical is None else (canonical, VERTICAL_UNITS[canonical])


def vertical_scale(unit: str | None) -> tuple[float | None, str]:
    """Metres per elevation unit from a band's unit name: ``(factor, note)``, factor None
    when the name is absent or not a length unit (see :func:`elevation_unit`)."""
    if not unit or not unit.strip():
        return None, "no vertical unit recorded"
    found = lookup_unit(unit)
    if found is None:
        return None, f"unknown vertical unit {unit!r}"
    return found[1], f"vertical unit {unit!r} = {found[1]:.10g} m"


_ANGULAR = ("degree", "radian", "grad", "gon", "arc", "second", "minute")


def linear_unit(crs) -> tuple[str, float]:
    """``(name, metres per unit)`` of a projected or engineering (``LOCAL_CS``) CRS's axes.

    :class:`InputError` for a CRS whose axes are not lengths (an engineering CRS in
    degrees, a vertical-only CRS).
    """
    if crs.is_projected:
        return crs.linear_units_factor
    wkt = crs.to_wkt()
    if re.match(r"\s*(VERT_CS|VERTCRS|VERTICALCRS)\[", wkt):
        raise InputError("the raster's CRS is vertical only and gives no horizontal units; "
                         "assign its horizontal CRS (gdal_edit.py -a_srs)")
    try:
        name, factor = crs.units_factor
    except Exception:  # noqa: BLE001 - rasterio raises CRSError for what it cannot read
        name, factor = None, None
    if not name or factor is None or not factor > 0 \
            or any(a in name.lower() for a in _ANGULAR):
        raise InputError(f"the raster's CRS ({crs.to_string()[:60]}) has no linear unit "
                         f"({name or 'none'}); assign a projected CRS (gdal_edit.py -a_srs) "
                         "or reproject it (gdalwarp -t_srs)")
    return name, float(factor)


def _block(wkt: str, start: int) -> str:
    """The bracketed WKT node that opens at ``wkt[start] == '['`` (quotes respected)."""
    depth, quoted = 0, False
    for i in range(start, len(wkt)):
        ch = wkt[i]
        if ch == '"':
            quoted = not quoted
        elif not quoted and ch in "[(":
            depth += 1
        elif not quoted and ch in "])":
            depth -= 1
            if depth == 0:
                return wkt[start:i + 1]
    return wkt[start:]


def vertical_crs_unit(crs) -> tuple[str, float, str] | None:
    """``(unit name, metres per unit, vertical CRS name)`` of a compound CRS's vertical
    axis, read from its WKT (WKT1 ``VERT_CS`` or WKT2 ``VERTCRS``); None if it has none."""
    try:
        wkt = crs.to_wkt()
    except Exception:  # noqa: BLE001 - no WKT, no vertical axis to read
        return None
    m = re.search(r"(VERT_CS|VERTCS|VERTCRS|VERTICALCRS)\[", wkt)
    if not m:
        return None
    node = _block(wkt, m.end() - 1)
    title = re.match(r'\["((?:[^"]|"")*)"', node)
    u = re.search(r'(?:LENGTHUNIT|UNIT)\[\s*"((?:[^"]|"")*)"\s*,\s*([0-9.eE+-]+)', node)
    if not u:
        return None
    try:
        factor = float(u.group(2))
    except ValueError:
        return None
    if not factor > 0:
        return None
    return u.group(1), factor, title.group(1) if title else "vertical CRS"


@dataclass(frozen=True)
class ElevationUnit:
    """Metres per elevation unit (``factor``), the unit's ``name`` and where it came from."""

    factor: float
    name: str
    source: str

    @property
    def note(self) -> str:
        return f"elevations in {plural(self.name)} ({self.factor:.10g} m), from {self.source}"


def plural(name: str) -> str:
    """``US survey foot`` -> ``US survey feet``, ``metre`` -> ``metres`` (the unit word only)."""
    if name == "elevation unit":
        return "elevation units"
    if name not in VERTICAL_UNITS:
        return f"units of {name!r}"
    head, sep, tail = name.partition(" (")
    words = head.split(" ")
    w = words[-1]
    words[-1] = {"foot": "feet", "Foot": "Feet", "inch": "inches"}.get(w, w + "s")
    return " ".join(words) + sep + tail


def elevation_unit(band_unit: str | None, crs, *, path: str = "",
                   option: str = "--zscale") -> ElevationUnit:
    """The unit of a DEM's elevations: band unit, vertical CRS, the CRS's linear unit,
    metres for geographic CRSs (see the module docstring).

    :class:`InputError` when the band names a unit that is not a known length: it is
    never taken as metres (``option`` names what to give instead).
    """
    where = f"{path}: " if path else ""
    has_crs = crs is not None and bool(crs)
    if band_unit and band_unit.strip():
        found = lookup_unit(band_unit)
        if found is None:
            if not has_crs:  # cells are elevation units: the unit cancels out
                return ElevationUnit(1.0, band_unit, "no CRS: cells are taken in the "
                                     "elevation unit")
            raise InputError(f"{where}the band's vertical unit {band_unit!r} is not a unit of "
                             f"length demshade knows; give {option} (metres per elevation "
                             "unit, e.g. 0.3048 for feet)")
        name, factor = found
        if not has_crs:
            return ElevationUnit(1.0, name, "no CRS: cells are taken in the elevation unit")
        return ElevationUnit(factor, name, f"the band's unit metadata ({band_unit!r})")
    if not has_crs:
        return ElevationUnit(1.0, "elevation unit", "no CRS: cells are taken in the "
                             "elevation unit")
    vert = vertical_crs_unit(crs)
    if vert is not None:
        name, factor, title = vert
        found = lookup_unit(name)
        if found is not None and abs(found[1] - factor) <= 1e-9 * factor:
            name, factor = found  # the table's exact factor (WKT rounds to 15 digits)
        return ElevationUnit(factor, name, f"the CRS's vertical axis ({title})")
    if crs.is_geographic:
        return ElevationUnit(1.0, "metre", "a geographic CRS with no vertical unit recorded")
    name, factor = linear_unit(crs)
    found = lookup_unit(name)
    if found is not None and abs(found[1] - factor) <= 1e-9 * factor:
        name = found[0]
    return ElevationUnit(factor, name, "the CRS's linear unit (no vertical unit recorded)")


def resolve_zscale(zscale, band_unit, crs, *, path: str = "",
                   option: str = "--zscale") -> tuple[float, str]:
    """Metres per elevation unit and a note: ``zscale`` when given, else the DEM's own
    unit (:func:`elevation_unit`), with a :class:`DemshadeWarning` whenever that unit is
    not the metre."""
    if zscale is not None:
        return float(zscale), f"elevations x {zscale:g} ({option})"
    unit = elevation_unit(band_unit, crs, path=path, option=option)
    if unit.factor != 1.0:
        warnings.warn(f"elevations taken as {plural(unit.name)} ({unit.factor:.7g} m) from "
                      f"{unit.source}; give {option} to override", DemshadeWarning,
                      stacklevel=3)
    return unit.factor, unit.note
