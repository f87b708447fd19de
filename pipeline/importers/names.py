"""The raw format's DAQ channel names (docs/raw-format.md) as the importer uses them:
what a name says (:func:`name_metadata`: ``floor3_acc`` is an absolute acceleration of
floor 3), a mistyped name's nearest (:func:`unknown_channel`), and the guess of a raw
name from a DAQ's own label (:func:`guess_channel`: ``"ACC 3F"`` -> ``floor3_acc``), for
``shaketable import --init``."""

from __future__ import annotations

import re

__all__ = [
    "DAQ_CHANNEL_NAMES",
    "DAQ_NAME",
    "guess_channel",
    "guess_time_unit",
    "guess_topic",
    "name_metadata",
    "unknown_channel",
]

#: The raw format's DAQ channel names (docs/raw-format.md), as patterns.
DAQ_CHANNEL_NAMES = (
    "base_disp", "base_acc", "floor<i>_disp", "floor<i>_acc", "floor<i>_vel",
    "actuator_disp", "actuator_cmd", "tendon<j>_force",
)  # fmt: skip
DAQ_NAME = re.compile(
    r"^(base_(disp|acc)|floor[1-9][0-9]*_(disp|acc|vel)|actuator_(disp|cmd)|tendon[1-9][0-9]*_force)$"
)

#: quantity, frame by a DAQ name's suffix (docs/raw-format.md: floor velocities come
#: from the differentiators, relative; the actuator's piston and command, relative).
_SUFFIX = {
    "disp": ("displacement", "absolute"),
    "acc": ("acceleration", "absolute"),
    "vel": ("velocity", "relative"),
    "force": ("force", "absolute"),
    "cmd": ("command", "relative"),
}


def name_metadata(name: str) -> dict[str, str]:
    """``quantity``, ``location`` and ``frame`` a raw DAQ name says (``floor3_acc``:
    acceleration, floor3, absolute; ``actuator_disp``: displacement, actuator,
    relative); empty for a name that is not the raw format's."""
    if not DAQ_NAME.match(name):
        return {}
    location, suffix = name.rsplit("_", 1)
    quantity, frame = _SUFFIX[suffix]
    if location == "actuator":
        frame = "relative"
    return {"quantity": quantity, "location": location, "frame": frame}


_QUANTITY = (
    ("force", r"load ?cell|\blc\b|force|kraft"),
    ("acc", r"\bacc\w*|accelerometer|beschl\w*|\ba\b"),
    ("vel", r"\bvel\w*|geschw\w*|\bv\b"),
    ("cmd", r"\bcmd\b|command|\bsoll\w*"),
    ("disp", r"\blvdt\b|\bdisp\w*|\bweg\b|\bd\b|\bx\b"),
)
_FLOOR = (
    r"\b(\d+)\s*(?:f|fl|og)\b",
    r"\b(?:floor|fl|f|story|storey|level)\s*(\d+)\b",
    r"\b(\d+)(?:st|nd|rd|th)?\s*(?:floor|story|storey)\b",
)


def _words(label: str) -> str:
    text = re.sub(r"[\[(][^\])]*[\])]", " ", label.lower())  # units: "(V)", "[g]"
    return re.sub(r"[_\-/.:,;]+", " ", text).strip()


def guess_channel(label: str) -> str | None:
    """The raw DAQ channel a DAQ's label names, where the words allow it: ``"ACC 3F"``
    -> ``floor3_acc``, ``"LVDT base"`` -> ``base_disp``, ``"Load cell T2"`` ->
    ``tendon2_force``, ``"Actuator command"`` -> ``actuator_cmd``; else None."""
    text = _words(label)
    if DAQ_NAME.match(text.replace(" ", "_")):
        return text.replace(" ", "_")
    quantity = next((q for q, pattern in _QUANTITY if re.search(pattern, text)), None)
    if quantity is None:
        return None
    if quantity == "force":
        m = re.search(r"(?:\bt|tendon|#|\bcell)\s*(\d+)\b", text)
        return f"tendon{m.group(1)}_force" if m else None
    location = None
    if re.search(r"\b(base|table|ground|shake)\b", text):
        location = "base"
    elif re.search(r"\b(actuator|act|piston|servo)\b", text):
        location = "actuator"
    else:
        for pattern in _FLOOR:
            m = re.search(pattern, text)
            if m:
                location = f"floor{int(m.group(1))}"
                break
    name = f"{location}_{quantity}" if location else None
    return name if name and DAQ_NAME.match(name) else None


def guess_topic(label: str) -> str | None:
    """The controller or table topic a label names: ``u_cmd``/``force command`` ->
    ``/controller/force_cmd``, ``v``/``switching`` -> ``/controller/switching``,
    ``drive`` -> ``/table/drive``; else None."""
    from pipeline.formats.raw import FORCE_CMD_TOPIC, SWITCHING_TOPIC, TABLE_DRIVE_TOPIC

    text = _words(label)
    if re.search(r"\bdrive\b|table ?(acc|target)", text):
        return TABLE_DRIVE_TOPIC
    if re.search(r"switch\w*|^v$|^s$", text):
        return SWITCHING_TOPIC
    if re.search(r"^u( cmd)?$|force ?(cmd|command)|control ?force", text):
        return FORCE_CMD_TOPIC
    return None


#: A time array's name: ``Time``, ``t``, ``Zeit``, ``timestamp``, ``t_daq [s]``, ...
_TIME_NAME = re.compile(r"^(t|time|zeit|timestamp|time ?stamp|t \w+|time \w+)$")


def guess_time_unit(label: str) -> str | None:
    """``s``/``ms``/``us``/``ns`` if ``label`` names a time array (``Time (ms)``,
    ``t [s]``, ``time_ms``; ``s`` when the name says no unit); else None."""
    unit = re.search(r"[(\[]\s*(s|ms|us|µs|ns)\s*[)\]]|_(s|ms|us|ns)$", label.strip().lower())
    if not _TIME_NAME.match(_words(re.sub(r"_(s|ms|us|ns)$", "", label.strip().lower()))):
        return None
    if unit is None:
        return "s"
    return (unit.group(1) or unit.group(2)).replace("µs", "us")


def unknown_channel(name: str) -> str:
    """Why ``name`` is not a channel: not a raw-format name, with the closest one."""
    import difflib

    m = re.match(r"^([a-z]+)([0-9]*)_([a-z]+)$", name)
    known = [n.replace("<i>", "1").replace("<j>", "1") for n in DAQ_CHANNEL_NAMES]
    if m:  # keep the number: flor2_acc -> floor2_acc
        known = [re.sub(r"1(?=_)", m.group(2) or "1", n) for n in known]
    close = difflib.get_close_matches(name, known, n=1, cutoff=0.6)
    hint = f" (did you mean [channels.{close[0]}]?)" if close else ""
    return (
        f"{name!r} is not a channel name of the raw format{hint}; the names are "
        f"{', '.join(DAQ_CHANNEL_NAMES)} (docs/raw-format.md)"
    )
