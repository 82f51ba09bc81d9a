"""SICK NAV350 reflector layout (``.imk``): writer and reader.

One landmark per line, ``globID x_mm y_mm type subtype size_mm layer``, integers separated by
single spaces, ``\\n`` line ends, header lines starting with ``#`` (map, units, counts).

What the public sources say, and where (SICKAG/sick_scan_xd, the newest snapshot read)
    - ``readNAVIMKfile`` in ``driver/src/sick_nav_scandata_parser.cpp`` (launch option
      ``nav_set_landmark_layout_by_imk_file`` in ``launch/sick_nav_350.launch``): an imk file is
      "stored using SOPAS ET", each line ``globID x_mm y_mm type subtype size_mm layer1 layer2
      layer3``; empty lines, lines starting with ``#`` and a line starting with ``globID`` are
      skipped; a line needs at least seven whitespace-separated fields, read with ``atoi`` as
      globID (16 bit), x_mm, y_mm (32 bit signed), type (8 bit), subtype (16 bit), size_mm
      (16 bit) and one or more layer ids (16 bit each). The driver needs at least 3 landmarks and
      uploads them in chunks of 50 with ``sMN mNLAYAddLandmark {x y type subtype size layerID
      {ID}}`` (``createNAV350BinaryAddLandmarkRequest``), where **subtype is sent as one byte**
      (``request.push_back((uint8_t)subType)``) although the file field is read as 16 bit. So:
      field order, widths and parsing are **verified**; :func:`read_imk` reads exactly that way.
    - The two layouts printed in sick_scan_xd issue 229 ("Error when using the NAV350 launchfile
      with a reflectors mapping", exported from SOPAS ET and loaded by the driver) have every line
      ``… 1 2 60 0``: type 1, subtype 2, size 60 mm, layer 0. The driver's own round-trip test
      (``parseNAV350BinaryUnittest``) fills landmarks with type 1, subtype 2, and the reflector
      size defaults to 80 mm (``NLMDReflSize 80``, ``nav_map_cfg_reflector_size``); its rviz
      markers draw every landmark as a cylinder of diameter ``size``. **Verified**: ``1 2 <size>``
      is what a real SOPAS export of a NAV350 layout carries.
    - **Not in those sources**: a table naming the type and subtype codes. sick_scan_xd's
      messages (``msg/NAVReflectorData.msg``) point to the "NAV-350 telegram listing", which
      is not public. A third-party NAV350 driver (hungvuhust/rtcrobot_nav350,
      ``scripts/mapping_mode_nav350.py``) sets the sensor's reflector type ``sWN NLMDReflType 2``
      with the comment "cyclin[der], 40 mm", i.e. 2 = cylindrical for that setting.

What is written here (assumed, consistent with the above)
    - ``type`` :data:`IMK_TYPE_REFLECTOR` (1): a reflector landmark, as in every published line.
    - ``subtype`` by the reflector's own type: :data:`IMK_SUBTYPE_CYLINDER` (2) for a
      ``cylinder`` (the published SOPAS lines, 60 mm poles; the ``NLMDReflType`` 2 = cylindrical
      convention) and :data:`IMK_SUBTYPE_FLAT` (1) for a ``flat`` reflector (the other value of
      that convention; no published flat layout was found). The assumption is the meaning of 1
      and 2, not the file format: check against a layout exported by SOPAS ET for your sensor
      and override with ``--imk-type``/``--imk-subtype`` (they replace the codes on every line).
    - ``size_mm``: a cylinder's diameter, a flat reflector's width, in whole millimetres
      (each reflector its own: ``extra`` entries may set type and size).
    - ``globID``: the reflector's sequence number in walking order (1-based), the ``seq`` column
      of the csv and html sheets, so the controller's landmark ids and the installer's sheet
      agree; more than 65,535 reflectors are refused.
    - ``x_mm``, ``y_mm``: map coordinates rounded to the nearest millimetre (the sensor's layout
      frame is taken to be the map frame).
    - ``layer``: one layer id, 0 by default (sick_scan_xd's default ``nav_curr_layer``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from reflectorcli.errors import UsageError

if TYPE_CHECKING:
    from reflectorcli.survey.plan import SurveyPlan

__all__ = [
    "IMK_TYPE_REFLECTOR",
    "IMK_SUBTYPE_CYLINDER",
    "IMK_SUBTYPE_FLAT",
    "IMK_TYPE_CYLINDER",
    "IMK_SUBTYPE_DEFAULT",
    "imk_codes",
    "IMK_MAX_GLOB_ID",
    "IMK_MIN_LANDMARKS",
    "imk_refusal",
    "survey_imk",
    "ImkLandmark",
    "read_imk",
]


#: landmark type of a reflector, as in SOPAS ET's exports (see the module notes)
IMK_TYPE_REFLECTOR = 1
#: subtype of a cylindrical reflector (pole), as in SOPAS ET's exports of pole layouts
IMK_SUBTYPE_CYLINDER = 2
#: subtype of a flat reflector (tape, plate): the other value of the NLMDReflType convention (assumed)
IMK_SUBTYPE_FLAT = 1
#: the codes written before each reflector's type was used (kept for callers: they name a cylinder)
IMK_TYPE_CYLINDER = IMK_TYPE_REFLECTOR
IMK_SUBTYPE_DEFAULT = IMK_SUBTYPE_CYLINDER
#: globID is a 16-bit field in the sensor.
IMK_MAX_GLOB_ID = 65_535
#: SICK's driver refuses a landmark layout with fewer landmarks (``readNAVIMKfile``: at least 3).
IMK_MIN_LANDMARKS = 3


def imk_refusal(n: int) -> str | None:
    """Why a layout of ``n`` reflectors cannot be an imk sheet, or None when it can."""
    if n < IMK_MIN_LANDMARKS:
        return (f"the layout has {n} reflector{'s' if n != 1 else ''}; SICK's NAV350 driver refuses a reflector "
                f"layout of fewer than {IMK_MIN_LANDMARKS} (a pose needs three landmarks)")
    return None



def imk_codes(plan: SurveyPlan) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """(type, subtype, size_mm) of every row from the reflector's own type and size.

    Planned reflectors have the map's ``reflectors:`` type and size; ``extra`` reflectors their
    own (matched by id, so a layout file with the map's extras keeps them).
    """
    n = len(plan)
    rp: Any = getattr(plan.topo, "reflectors", None)
    default_flat = rp is not None and getattr(rp, "type", "cylinder") == "flat"
    flat = np.full(n, default_flat, dtype=bool)
    default_size = (float(rp.width) if rp is not None and default_flat and rp.width is not None
                    else float(plan.layout.diameter))
    size = np.full(n, default_size)
    shape = getattr(rp, "extra_shape", ()) if rp is not None else ()
    if shape and rp is not None:
        row_of = {rid: k for k, rid in enumerate(plan.ids)}
        for (eid, _, _), (kind, sz, _) in zip(rp.extra, shape):
            k = row_of.get(eid)
            if k is not None:
                flat[k] = kind == "flat"
                size[k] = sz
    types = np.full(n, IMK_TYPE_REFLECTOR, dtype=np.int64)
    subtypes = np.where(flat, IMK_SUBTYPE_FLAT, IMK_SUBTYPE_CYLINDER).astype(np.int64)
    return types, subtypes, np.rint(size * 1000.0).astype(np.int64)


def survey_imk(plan: SurveyPlan, *, layer: int = 0, landmark_type: int | None = None,
               subtype: int | None = None) -> str:
    """The SICK NAV350 reflector layout (``.imk``) text; see the module notes for the choices.

    ``landmark_type`` and ``subtype``, when given, replace the codes on every line (the
    ``--imk-type``/``--imk-subtype`` overrides); by default each reflector gets its own
    (:func:`imk_codes`).

    Raises :class:`~reflectorcli.errors.UsageError` when the layout has more reflectors than
    the sensor's 16-bit landmark ids allow, or a field is out of its range.
    """
    n = len(plan)
    refusal = imk_refusal(n)
    if refusal is not None:
        raise UsageError(refusal, hint="add reflectors to the map (or check its roads) before writing an imk sheet")
    if n > IMK_MAX_GLOB_ID:
        raise UsageError(f"the layout has {n:,} reflectors; a SICK reflector layout holds at most "
                         f"{IMK_MAX_GLOB_ID:,}", hint="survey the site in parts (one map per area)")
    if not 0 <= layer <= 65_535:
        raise UsageError(f"imk layer must be 0..65535, got {layer}")
    # the driver sends subtype as one byte (mNLAYAddLandmark), though the file field is 16 bit
    if (landmark_type is not None and not 0 <= landmark_type <= 255) or (subtype is not None and not 0 <= subtype <= 255):
        raise UsageError("imk landmark type and subtype must be 0..255 (one byte each in the sensor's telegram)")
    types, subtypes, size_mm = imk_codes(plan)
    if landmark_type is not None:
        types[:] = landmark_type
    if subtype is not None:
        subtypes[:] = subtype
    if n and (size_mm.max() > 65_535 or size_mm.min() < 1):
        raise UsageError("a reflector's size does not fit the imk size field (1..65535 mm)")
    mm = np.rint(plan.xy * 1000.0).astype(np.int64) if n else np.zeros((0, 2), dtype=np.int64)
    if n and np.abs(mm).max() > 2**31 - 1:
        raise UsageError("a reflector lies more than 2,147 km from the origin; imk coordinates are 32-bit mm")
    if landmark_type is None and subtype is None:
        codes = (f"type {IMK_TYPE_REFLECTOR} (reflector), subtype {IMK_SUBTYPE_CYLINDER} cylinder / "
                 f"{IMK_SUBTYPE_FLAT} flat, size = diameter / width")
    else:
        codes = f"type and subtype set by hand ({sorted(set(types.tolist()))}, {sorted(set(subtypes.tolist()))})"
    lines = [
        f"# reflector layout (landmark layout) for SICK NAV350 laser positioning: map {plan.layout.map_name}",
        "# written by reflectorcli survey; globID = seq of the installer's sheet (walking order)",
        f"# map id {plan.layout.map_name} version {plan.layout.map_version} (the same as the layout file's and the "
        "fleet export's)",
        f"# units: mm; {codes}; layer {layer}",
        f"# reflectors: {n}",
        "# globID x_mm y_mm type subtype size_mm layer",
    ]
    lines += [f"{i + 1} {int(mm[i, 0])} {int(mm[i, 1])} {int(types[i])} {int(subtypes[i])} {int(size_mm[i])} {layer}"
              for i in range(n)]
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class ImkLandmark:
    glob_id: int
    x_mm: int
    y_mm: int
    type: int
    subtype: int
    size_mm: int
    layers: tuple[int, ...]


def read_imk(text: str, *, file: str = "<imk>") -> list[ImkLandmark]:
    """Parse an imk text the way SICK's public driver does: skip ``#`` and ``globID`` lines.

    Raises :class:`~reflectorcli.errors.InputError` for a line with fewer than seven fields or a
    field that is not an integer (the driver would skip such a line silently).
    """
    from reflectorcli.errors import InputError, Issue

    out: list[ImkLandmark] = []
    issues: list[Issue] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#") or line.startswith("globID"):
            continue
        fields = line.split()
        if len(fields) < 7:
            issues.append(Issue(file, lineno, "<line>", f"needs at least 7 fields, has {len(fields)}"))
            continue
        try:
            vals = [int(f) for f in fields]
        except ValueError:
            issues.append(Issue(file, lineno, "<line>", "fields must be whole numbers"))
            continue
        out.append(ImkLandmark(vals[0], vals[1], vals[2], vals[3], vals[4], vals[5], tuple(vals[6:])))
    if issues:
        raise InputError(issues)
    return out


# ----------------------------------------------------------------------------- writing
