"""Loading learned navigators from model files (weights + JSON card, never pickle)."""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path

from geomagnav.agents.base import Navigator
from geomagnav.agents.card_schema import migrate
from geomagnav.agents.gated import LEADS, MIN_DECIDE_STEP, NoiseGatedNavigator
from geomagnav.agents.learned import CARD_FORMAT, LearnedNavigator
from geomagnav.agents.referenced import HULL_ALWAYS_DEG, HULL_ALWAYS_WORLD_DEG, BodyFromReference, ReferencedChoice
from geomagnav.agents.search import StuckSearch
from geomagnav.envs.sensor import DEFAULT_SENSOR, SensorName, check_sensor, get_sensor
from geomagnav.field import Region
from geomagnav.inputs.kinds import InputOptions, input_kind
from geomagnav.reading import MiB, parse_json, read_input

#: Largest model card read (the shipped cards are a few kB).
CARD_MAX_BYTES = 16 * MiB


def shipped_model(name: str) -> Path | None:
    """The model card shipped with the package under ``name`` (e.g. ``ppo-lstm``), if any."""
    path = Path(str(resources.files("geomagnav"))) / "models" / f"{name}.json"
    return path if path.is_file() else None


def model_card_path(name: str, model: str | Path | None) -> Path:
    """The card of ``model`` (a card's path, the name of a shipped model, or None for the shipped ``name``)."""
    if model is not None and not Path(model).exists() and shipped_model(str(model)) is not None:
        model = shipped_model(str(model))
    path = Path(model) if model is not None else shipped_model(name)
    if path is None:
        raise ValueError(f"no {name} model is shipped with this version; train one "
                         f"(geomagnav train --algo {name}) and pass --model PATH")
    if not path.exists():
        raise ValueError(f"model file {path} not found")
    return path


def read_card(path: Path, name: str) -> dict:
    """The JSON card at ``path``, checked to be a geomagnav model card of algorithm ``name``."""
    try:
        card = parse_json(read_input(path, "model file", CARD_MAX_BYTES), f"model file {path}")
    except FileNotFoundError:
        raise ValueError(f"model file {path} not found") from None
    except ValueError:  # JSONDecodeError, or a device, a directory, binary data, too deep a nesting
        raise ValueError(f"model file {path} is not a geomagnav model card (JSON)") from None
    if not isinstance(card, dict) or card.get("format") != CARD_FORMAT:
        raise ValueError(f"model file {path} is not a geomagnav model card")
    if card.get("algorithm") != name:
        raise ValueError(f"model file {path} holds a {card.get('algorithm')!r} model, not {name!r}")
    return migrate(card, path)


def at_home(region: Region | None) -> bool:
    """Whether ``region`` (None: the paper's) is the paper's region, where the paper-region models fly."""
    return region is None or region == Region()


def hull_always_deg(region: Region | None) -> float:
    """The stated heading error from which the heading reference's default flies the hull's reading in
    ``region``: :data:`~geomagnav.agents.referenced.HULL_ALWAYS_DEG` at home, else
    :data:`~geomagnav.agents.referenced.HULL_ALWAYS_WORLD_DEG`."""
    return HULL_ALWAYS_DEG if at_home(region) else HULL_ALWAYS_WORLD_DEG


def shipped_name(name: str, sensor: SensorName, region: Region | None = None) -> str:
    """The shipped model that ``--agent name`` picks for ``sensor`` in ``region`` (None: the paper's).

    strapdown: ``name-strapdown``, the world navigator, everywhere. ned: ``name`` (for ppo-lstm the
    noise-gated pair trained in the paper's region) in the paper's region, where it is the better one,
    and ``name-world`` elsewhere where that is shipped: the paper-region models do not carry to other
    regions (docs/learned.md, World navigators). A sensor that extends another (``heading-ref`` extends ned)
    has its own models by that rule too (``name-heading-ref`` in the paper's region, ``name-heading-ref-world``
    elsewhere) and takes the extended sensor's where none of its own is shipped."""
    model = get_sensor(sensor)
    home = at_home(region)
    if model.model_suffix:
        if model.extends is None:
            return f"{name}{model.model_suffix}"
        own = f"{name}{model.model_suffix}{'' if home else '-world'}"
        return own if shipped_model(own) is not None else shipped_name(name, model.extends, region)
    if home or shipped_model(f"{name}-world") is None:
        return name
    return f"{name}-world"


SEARCHING_DEFAULTS: frozenset[tuple[str, SensorName]] = frozenset({("ppo-lstm", "ned"), ("ppo-lstm", "strapdown")})
"""The shipped defaults (navigator, sensor) flown with :class:`~geomagnav.agents.search.StuckSearch` away from
the paper's region, where a field with a crust has minima of the signature distance away from the target
(docs/results.md, the crust). At home the paper-region figures stay the paper's navigators'; the heading
reference's default goes without, as its two pairs and their choice already take most of its decision time
(docs/navigators.md). ``--model NAME`` flies a shipped card as it is, without the search."""


def searches_by_default(name: str, sensor: SensorName | None, region: Region | None) -> bool:
    """Whether the shipped default of ``name`` for ``sensor`` (None: the default sensor) in ``region`` is flown
    with ``+search`` (:data:`SEARCHING_DEFAULTS`)."""
    return not at_home(region) and (name, sensor or DEFAULT_SENSOR) in SEARCHING_DEFAULTS


def card_sensor(card: dict) -> SensorName:
    """The sensor a model of a migrated card (:func:`read_card`) was trained with: its env's (a pair written
    without an env: the default sensor)."""
    return check_sensor(card["env"].get("sensor")) if isinstance(card.get("env"), dict) else DEFAULT_SENSOR


def load_learned_navigator(name: str, model: str | Path | None, sensor: SensorName | None = None,
                           region: Region | None = None) -> Navigator:
    """``model``: a card's path, the name of a shipped model, or None for the shipped model of ``name``
    for ``sensor`` in ``region`` (:func:`shipped_name`). With ``sensor`` given, a model trained with the
    other sensor is refused. A card with ``members`` is a noise-gated pair (:mod:`geomagnav.agents.gated`)
    of the cards it names (paths relative to its folder). Without ``model`` and ``sensor`` the shipped
    model is the NED one, the env's default sensor, for ``region`` too. A default of
    :data:`SEARCHING_DEFAULTS` away from the paper's region comes wrapped in its search."""
    if model is None and searches_by_default(name, sensor, region):
        return StuckSearch(load_learned_navigator(name, shipped_name(name, sensor or DEFAULT_SENSOR, region), sensor,
                                                  region))
    recovered = None if sensor is None else get_sensor(sensor).recovers
    if model is None and recovered is not None and shipped_model(shipped_name(name, recovered, region)):
        return _referenced_choice(name, sensor, recovered, region)
    if model is None and (sensor not in (None, DEFAULT_SENSOR) or region is not None):
        wanted = sensor or DEFAULT_SENSOR
        model = shipped_model(shipped_name(name, wanted, region))
        if model is None:
            raise ValueError(f"no {name} model for the {wanted} sensor is shipped yet; train one (geomagnav train "
                             f"--algo {name} --sensor {wanted} --inputs strapdown-world --world --out DIR) and pass "
                             f"--model DIR/{name}.json")
    path = model_card_path(name, model)
    card = read_card(path, name)
    if "members" in card:
        navigator = _load_gated(path, card, name)
    else:
        navigator = _load_single(path, card, name)
    if sensor is not None and recovered == navigator.sensor:
        return BodyFromReference(navigator, sensor)
    if sensor is not None and not get_sensor(sensor).feeds(navigator.sensor):
        raise ValueError(f"model {path.name} was trained with the {navigator.sensor} sensor, not {sensor}; "
                         f"use it with --sensor {navigator.sensor} or pick a {sensor} model")
    return navigator


def _referenced_choice(name: str, sensor: SensorName, recovered: SensorName, region: Region | None) -> Navigator:
    """The default of ``name`` for a sensor that also gives back another's reading: its own shipped model (or
    where none is shipped the extended sensor's default) and the recovered one's, chosen by the stated error
    (:class:`~geomagnav.agents.referenced.ReferencedChoice`)."""
    own = shipped_name(name, sensor, region)
    if get_sensor(sensor).extends is None:
        return load_learned_navigator(name, own, sensor, region)
    direct = load_learned_navigator(name, own, sensor, region)
    body = load_learned_navigator(name, shipped_name(name, recovered, region), sensor, region)
    assert isinstance(body, BodyFromReference)  # the recovered sensor's model, loaded for this sensor
    return ReferencedChoice(direct.name, direct, body, hull_always_deg=hull_always_deg(region))


def _load_single(path: Path, card: dict, name: str) -> Navigator:
    weights = card_file(path, card.get("weights"), "weights file")
    if not weights.is_file():
        raise ValueError(f"model file {path}: its weights file {weights.name!r} is missing")
    missing = [key for key in ("inputs", "input_options") if key not in card]  # a migrated card has both
    if missing:
        raise ValueError(f"model file {path}: its card has no {missing[0]!r}")
    inputs = card["inputs"]
    try:
        options = InputOptions.from_card(card["input_options"])
        kind = input_kind(inputs, options=options)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"model file {path}: {exc}") from None
    obs_dim = weights_obs_dim(weights)
    if obs_dim != kind.width:
        raise ValueError(f"model file {path}: its inputs {inputs!r} are {kind.width} numbers, but its weights "
                         f"{weights.name} take {obs_dim}")
    if name == "ppo-lstm":
        from geomagnav.agents.fast_policy import NumpyLSTMActor
        from geomagnav.agents.ppo_lstm import PPOLSTMAgent

        try:
            policy = NumpyLSTMActor(PPOLSTMAgent.load(weights))
        except Exception as exc:  # safetensors raises its own types on damaged files
            raise ValueError(f"model weights {weights} are damaged or not a PPO-LSTM model: {exc}") from None
    else:
        from geomagnav.agents.sb3_ppo import SB3PPOPolicy

        try:
            policy = SB3PPOPolicy.load(weights)
        except Exception as exc:  # safetensors raises its own types on damaged files
            raise ValueError(f"model weights {weights} are damaged or not a PPO model: {exc}") from None
    return LearnedNavigator(name, policy, inputs, card_sensor(card), options)


def card_file(card_path: Path, name: object, what: str) -> Path:
    """The file ``name`` that a card refers to: a plain name or relative path inside the card's folder
    (ValueError for an absolute path, one that climbs out with ``..``, or a non-string)."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"model file {card_path}: its {what} must be a file name, got {name!r}")
    folder = card_path.parent.resolve()
    file = (folder / name).resolve()
    if Path(name).is_absolute() or not file.is_relative_to(folder):
        raise ValueError(f"model file {card_path}: its {what} {name!r} lies outside the card's folder")
    return card_path.parent / name


def weights_obs_dim(weights: Path) -> int:
    """The policy input size a weights file records in its metadata (both PPO formats store it)."""
    from safetensors import safe_open

    try:
        with safe_open(str(weights), framework="pt") as fh:
            return int((fh.metadata() or {})["obs_dim"])
    except Exception as exc:  # safetensors raises its own types on damaged files
        raise ValueError(f"model weights {weights} are damaged or not a geomagnav model: {exc}") from None


def _load_gated(path: Path, card: dict, name: str) -> Navigator:
    members = card["members"]
    if isinstance(members, dict) and "parallel" in members:
        raise ValueError(f"model file {path}: a pair has no 'parallel' member, only a 'quiet' and a 'noisy' one")
    if not isinstance(members, dict) or set(members) != {"quiet", "noisy"}:
        raise ValueError(f"model file {path}: 'members' must name a 'quiet' and a 'noisy' model card")
    loaded = {}
    for role, file in members.items():
        member = card_file(path, file, f"{role} member")
        if not member.is_file():
            raise ValueError(f"model file {path}: its {role} member {file!r} is missing")
        if member.resolve() == path.resolve():
            raise ValueError(f"model file {path}: its {role} member {file!r} is the pair itself")
        if "members" in read_card(member, name):  # checked before loading: pairs could name each other
            raise ValueError(f"model file {path}: its {role} member {file!r} is itself a pair")
        navigator = load_learned_navigator(name, member)
        assert isinstance(navigator, LearnedNavigator)
        loaded[role] = navigator
    return NoiseGatedNavigator(name, loaded["quiet"], loaded["noisy"], **gate_options(path, card.get("gate", {})))


def gate_options(path: Path, gate: object) -> dict[str, float | int | str]:
    """The ``gate`` section of a pair's card, checked: ``threshold_nT`` a finite number > 0 (nT),
    ``decide_at_step`` an integer >= 4, ``lead`` quiet or noisy, ``line_fit`` true or false; missing keys keep
    the navigator's defaults (a card written before ``line_fit`` has it false by its migration,
    :mod:`.card_schema`). ``parallel`` and ``parallel_deg`` are refused: they would gate a third member, which
    no pair has."""
    if not isinstance(gate, dict):
        raise ValueError(f"model file {path}: 'gate' must be an object, got {type(gate).__name__}")
    for key in ("parallel", "parallel_deg"):
        if key in gate:
            raise ValueError(f"model file {path}: a pair's gate has no {key!r}: it chooses between 'quiet' and "
                             "'noisy' only")
    out: dict[str, float | int | str] = {}
    if "line_fit" in gate:
        if not isinstance(gate["line_fit"], bool):
            raise ValueError(f"model file {path}: gate line_fit must be true or false, got {gate['line_fit']!r}")
        out["line_fit"] = gate["line_fit"]
    if "threshold_nT" in gate:
        value = gate["threshold_nT"]
        if isinstance(value, bool) or not isinstance(value, int | float) or not (math.isfinite(value) and value > 0):
            raise ValueError(f"model file {path}: gate threshold_nT must be a number of nT > 0, got {value!r}")
        out["threshold_nT"] = float(value)
    if "decide_at_step" in gate:
        value = gate["decide_at_step"]
        if isinstance(value, bool) or not isinstance(value, int) or value < MIN_DECIDE_STEP:
            raise ValueError(f"model file {path}: gate decide_at_step must be an integer >= {MIN_DECIDE_STEP}, "
                             f"got {value!r}")
        out["decide_at_step"] = value
    if "lead" in gate:
        if gate["lead"] not in LEADS:
            raise ValueError(f"model file {path}: gate lead must be one of {', '.join(LEADS)}, got {gate['lead']!r}")
        out["lead"] = gate["lead"]
    return out
