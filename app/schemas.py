"""The API's JSON bodies (pydantic v2), kept apart from the SQLAlchemy tables.

Shapes follow docs/INTERFACES.md. Every float a client sends must be finite: JSON's NaN and
Infinity literals are rejected with a 422, never stored.
"""

from __future__ import annotations

import math
from datetime import datetime
from typing import Annotated, Any, Literal, Required, cast

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    FiniteFloat,
    SerializerFunctionWrapHandler,
    StringConstraints,
    model_serializer,
    model_validator,
)
from typing_extensions import TypedDict

NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.\-]*$"
# The database's INTEGER (PostgreSQL int4): larger ids or seeds cannot exist.
MAX_INT = 2**31 - 1


# Deepest nesting accepted in free JSON (info, metadata, settings): deeper documents made the
# answer's serialisation fail (a 500) after they were stored.
MAX_JSON_DEPTH = 32


def _utf8(text: str, where: str) -> None:
    """Raises ValueError when the text holds a lone surrogate (JSON's `\\ud800` escapes).

    Such text is stored, then every answer that carries it fails to encode (a 500 on each
    later read of the study's trials).
    """
    try:
        text.encode("utf-8")
    except UnicodeEncodeError as error:
        raise ValueError(
            f"{where or 'the value'} is not valid Unicode text ({error.reason}: "
            f"{text[error.start : error.end]!a}); send UTF-8 text"
        ) from None


def _finite_json(value: Any, where: str = "", depth: int = 0) -> Any:
    """Gives the JSON value back, or raises ValueError naming a NaN, an infinity or deep nesting."""
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(
            f"{where or 'the value'} is {value}; JSON numbers must be finite (send null instead)"
        )
    if isinstance(value, str):
        _utf8(value, where)
    if isinstance(value, dict | list) and depth >= MAX_JSON_DEPTH:
        raise ValueError(
            f"{where or 'the value'} is nested more than {MAX_JSON_DEPTH} levels deep; flatten it"
        )
    if isinstance(value, dict):
        for key, item in value.items():
            _utf8(key, f"a key in {where or 'the object'}")
            _finite_json(item, f"{where}.{key}" if where else str(key), depth + 1)
    elif isinstance(value, list):
        for index, item in enumerate(value):
            _finite_json(item, f"{where}[{index}]", depth + 1)
    return value


JSONObject = Annotated[dict[str, Any], AfterValidator(_finite_json)]
Name = Annotated[str, StringConstraints(min_length=1, max_length=100, pattern=NAME_PATTERN)]


# Keys checked too: a lone surrogate in a parameter name made the 422 naming it a 500.
def _point(value: dict[str, Any]) -> dict[str, Any]:
    """Gives the point back, or raises ValueError naming a value no parameter can take."""
    for name, item in value.items():
        _utf8(name, "a parameter name")
        if isinstance(item, float) and not math.isfinite(item):
            raise ValueError(f"{name} must be a finite number, not {item}")
        if isinstance(item, str):
            _utf8(item, name)
        elif not isinstance(item, bool | int | float):
            raise ValueError(
                f"{name} must be a number, or one of its choices (a string, number or boolean); "
                f"got {type(item).__name__}"
            )
    return value


# A point: each parameter's value (a number, or one of a choice parameter's choices), checked by
# the study's parameters where it is used (rules.point_vector).
Point = Annotated[dict[str, Any], AfterValidator(_point)]
# Free text stored in a column; PostgreSQL text cannot hold a NUL character.
Text = Annotated[str, StringConstraints(max_length=2000, pattern=r"^[^\x00]*$")]
Worker = Annotated[str, StringConstraints(max_length=200, pattern=r"^[^\x00]*$")]
State = Literal["pending", "complete", "failed", "expired"]
# The optimizer's search states (Optimizer.search_state).
SearchState = Literal["exploring", "exploiting one mode"]


class _Body(BaseModel):
    # A misspelt key is an error, not silently ignored; and a value of the wrong JSON type is
    # one too (strict): `{"reward": true}` was stored as 1.0, `"0.5"` as 0.5. An integer is
    # still a number.
    model_config = ConfigDict(extra="forbid", strict=True)


# A parameter's value in a point: a number, or one of a choice parameter's choices.
Value = bool | int | float | str
ChoiceValue = Annotated[Value, AfterValidator(_finite_json)]
Kind = Literal["float", "int", "choice"]


class WrittenParameter(TypedDict, total=False):
    """A parameter as answers give it: the keys its type needs (a float range: name, low,
    high; a log scale adds `log`, an integer `type`, a choice `type` and `choices`)."""

    name: Required[str]
    low: float
    high: float
    type: Kind
    log: bool
    choices: list[Value]


class Parameter(_Body):
    """One tuned parameter: a float or integer range (`log` for a log scale), or choices."""

    name: Name
    low: FiniteFloat | None = Field(default=None, description="lower bound (not for choices)")
    high: FiniteFloat | None = Field(default=None, description="upper bound, > low")
    type: Kind | None = Field(
        default=None,
        description="float (the default), int (whole numbers), or choice (given `choices`)",
    )
    log: bool = Field(
        default=False, description="search on a log scale (low > 0): gains that span decades"
    )
    choices: list[ChoiceValue] | None = Field(
        default=None,
        min_length=2,
        max_length=1000,
        description="the values of a choice parameter (strings, numbers or booleans)",
    )

    @model_validator(mode="after")
    def _consistent(self) -> Parameter:
        kind = self.type or ("choice" if self.choices is not None else "float")
        self.type = kind
        if kind == "choice":
            if self.choices is None:
                raise ValueError(f"parameter {self.name!r} of type 'choice' needs `choices`")
            if self.low is not None or self.high is not None or self.log:
                raise ValueError(
                    f"parameter {self.name!r} has choices: it takes no low, high or log"
                )
            keys = [(type(c).__name__, c) for c in self.choices]
            if len(set(keys)) != len(keys):
                raise ValueError(f"parameter {self.name!r} has repeated choices")
            return self
        if self.choices is not None:
            raise ValueError(f"parameter {self.name!r} of type {kind!r} takes low and high")
        if self.low is None or self.high is None:
            raise ValueError(f"parameter {self.name!r} needs low and high")
        if not self.low < self.high:
            raise ValueError(
                f"parameter {self.name!r} has low={self.low} >= high={self.high}; give low < high"
            )
        if self.log and self.low <= 0:
            raise ValueError(
                f"parameter {self.name!r} is on a log scale: it needs low > 0, got {self.low}"
            )
        if kind == "int" and not (self.low.is_integer() and self.high.is_integer()):
            raise ValueError(
                f"parameter {self.name!r} is an integer: low and high must be whole numbers"
            )
        return self

    @model_serializer(mode="wrap")
    def _written(self, handler: SerializerFunctionWrapHandler) -> WrittenParameter:
        # As a user writes it: a float range as {"name", "low", "high"}, what a type adds only
        # where it has one (so plain studies answer, and are stored, as before types).
        out: dict[str, Any] = handler(self)
        if out.get("type") == "float":
            del out["type"]
        if out.get("log") is False:
            del out["log"]
        return cast(WrittenParameter, {k: v for k, v in out.items() if v is not None})

    @property
    def plain(self) -> bool:
        """Whether it is a float on a linear scale (what every parameter was before types)."""
        return self.type in (None, "float") and not self.log

    def spec(self) -> dict[str, Any]:
        """Gives it as the optimizer's `parameters=` entry."""
        if self.type == "choice":
            return {"name": self.name, "choices": list(self.choices or [])}
        return {
            "name": self.name,
            "low": self.low,
            "high": self.high,
            "type": self.type or "float",
            "log": self.log,
        }

    def coordinate(self, value: Any, what: str) -> float:
        """Gives the optimizer's coordinate of a value (a choice's index into its choices);
        ValueError says what is wrong."""
        if self.type == "choice":
            choices = self.choices or []
            for index, choice in enumerate(choices):
                if type(choice) is type(value) and choice == value:
                    return float(index)
            raise ValueError(
                f"{what} has {self.name}={value!r}, not one of its choices "
                f"{', '.join(map(repr, choices))}"
            )
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"{what} has {self.name}={value!r}; it takes a number")
        number = float(value)
        assert self.low is not None and self.high is not None
        if not self.low <= number <= self.high:
            raise ValueError(
                f"{what} has {self.name}={number}, outside its bounds [{self.low}, {self.high}]; "
                "give a value inside them"
            )
        if self.type == "int" and not number.is_integer():
            raise ValueError(f"{what} has {self.name}={number}; it takes a whole number")
        return number

    def value(self, coordinate: float) -> Value:
        """Gives the user's value of an optimizer coordinate: a float, an int or a choice."""
        if self.type == "choice":
            return (self.choices or [])[round(coordinate)]
        if self.type == "int":
            return round(coordinate)
        return float(coordinate)


class StudyCreate(_Body):
    """`POST /v1/studies`: a new study."""

    name: Name = Field(description="unique; letters, digits, '_', '.', '-'")
    parameters: list[Parameter] = Field(min_length=1, max_length=1000)
    settings: JSONObject = Field(
        default_factory=dict,
        description="optimizer settings (see Settings.from_dict), plus `lease_seconds`",
    )
    initial_points: list[Point] | None = Field(
        default=None, description="points served first, in order, before any mode search"
    )
    metadata: JSONObject = Field(default_factory=dict, description="free JSON kept with it")
    seed: int = Field(default=0, ge=0, le=MAX_INT, description="seed of its random choices")
    direction: Literal["maximize", "minimize"] = Field(
        default="maximize",
        description="whether a higher reward is better (the default) or a lower one (a cost); "
        "rewards are stored, shown and exported as told",
    )

    @model_validator(mode="after")
    def _unique_parameter_names(self) -> StudyCreate:
        names = [p.name for p in self.parameters]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise ValueError(f"parameter names must be unique; repeated: {', '.join(repeated)}")
        return self


class AskRequest(_Body):
    """`POST …/ask`."""

    worker: Worker | None = None


class TellRequest(_Body):
    """`POST …/trials/{id}/tell`: the episode's return."""

    reward: FiniteFloat = Field(description="finite; higher is better")
    info: JSONObject | None = None


class FailRequest(_Body):
    """`POST …/trials/{id}/fail`: the episode could not be run."""

    reason: Text | None = None
    retry: bool = Field(
        default=False,
        description=(
            "false (the default): the model counts the failure as the worst reward told so far "
            "at that point, so the point is never handed out again; true: the point is released "
            "to be tried again (a flaky episode), until it has failed twice"
        ),
    )


class TrialCreate(_Body):
    """`POST …/trials`: a completed trial from elsewhere (a demonstration, imported history)."""

    params: Point
    reward: FiniteFloat
    info: JSONObject | None = None
    worker: Worker | None = None


class PredictRequest(_Body):
    """`POST …/predict`: points at which to evaluate the model."""

    points: list[Point] = Field(min_length=1, max_length=10_000)


class TrialPublic(BaseModel):
    """A trial as clients see it."""

    id: int
    number: int = Field(description="the trial's place in its study: 0, 1, 2 …")
    study: str
    state: State
    params: dict[str, Value]
    reward: float | None
    info: dict[str, Any] | None
    mean: float | None
    std: float | None
    merit: float | None
    confidence_share: float | None
    shift: float | None
    initial: bool
    worker: str | None
    reason: str | None
    released: bool = Field(
        default=False,
        description="a failed trial whose point was released for another try (`retry: true`)",
    )
    asked_at: datetime
    told_at: datetime | None
    lease_expires_at: datetime | None


class Counts(BaseModel):
    """How many trials a study has in each state."""

    pending: int = 0
    complete: int = 0
    failed: int = 0
    expired: int = 0


class Model(BaseModel):
    """The optimizer's current hyperparameters, widths per parameter (unit-box length scales)."""

    amplitude: float
    noise: float
    widths: dict[str, float]
    max_step: float
    kappa: float
    merit_at_infinity: float
    fitted_trials: int | None = Field(
        default=None,
        description=(
            "how many of the first told trials the fitted hyperparameters come from (null: none "
            "fitted, they are fixed or too few trials are told); refits run in the background, "
            "so right after a tell this can lag the schedule's refit"
        ),
    )
    warped: bool = Field(
        default=False,
        description=(
            "the GP models a warp of the rewards, which explained them better (setting "
            "`warping`); amplitude and noise are then in reward units at the best told trial"
        ),
    )
    noise_prior: Literal["lognormal", "flat"] = Field(
        default="lognormal",
        description=(
            "the prior σs was fitted under: 'flat' where the rewards looked noise-free, which "
            "explained them better than the log-normal prior (setting `noise_prior`)"
        ),
    )
    search: SearchState = Field(
        default="exploring",
        description=(
            "'exploiting one mode' when the merit far from the data is below the best told "
            "reward and the last 5 trials lie within one width of each other: no unexplored "
            "region can win until its σ grows"
        ),
    )
    search_note: str = Field(default="", description="why the search is in that state")


class StudyPublic(BaseModel):
    """A study as clients see it."""

    name: str
    parameters: list[Parameter]
    settings: dict[str, Any] = Field(
        description=(
            "the settings the study runs with, resolved when it was created: every optimizer "
            "key with the defaults of `settings_version` and its preset filled in, plus "
            "`lease_seconds` when the study set one"
        )
    )
    settings_version: int = Field(
        description="the version of the defaults the settings were resolved with"
    )
    initial_points: list[dict[str, Value]] | None
    metadata: dict[str, Any] | None = Field(
        description="the free JSON kept with it (null in `GET /v1/studies` without `full=true`)"
    )
    seed: int
    direction: Literal["maximize", "minimize"] = "maximize"
    created_at: datetime
    counts: Counts
    best: TrialPublic | None
    model: Model | None


class AskAnswer(BaseModel):
    """`POST …/ask`'s answer: the trial to run and what the model expects of it."""

    trial_id: int
    number: int = Field(description="the trial's place in its study: 0, 1, 2 …")
    params: dict[str, Value]
    mean: float | None
    std: float | None
    merit: float | None
    confidence_share: float | None
    shift: float | None
    initial: bool
    complete: bool = Field(
        default=True,
        description=(
            "false: the mode search stopped at the study's `search_seconds` deadline and gave "
            "the best mode found by then (the search is anytime: each of its steps raised the "
            "merit)"
        ),
    )
    lease_expires_at: datetime | None


class Prediction(BaseModel):
    """μ, σ and merit at one point, and the noise σs of a trial there."""

    mean: float
    std: float = Field(description="σ, the confidence in μ: the merit is μ + κσ")
    merit: float
    noise: float = Field(
        description="σs, the spread of one trial's reward around μ there: the same everywhere "
        'unless the setting noise_model is "heteroscedastic"'
    )


class Recommendation(BaseModel):
    """`GET …/recommendation`: the point to deploy, the told trial of the best posterior mean
    (with noisy returns the best told reward is often a lucky draw; μ averages the trials
    around it)."""

    trial_id: int = Field(description="the told trial at the recommended point")
    params: dict[str, Value]
    mean: float = Field(description="the model's μ there, in reward units")
    std: float = Field(description="σ of μ there")
    reward: float = Field(description="the reward told there")


class SettingKey(BaseModel):
    """One key of a study's settings."""

    name: str
    type: str
    default: Any
    bounds: str
    meaning: str


class SettingsReference(BaseModel):
    """`GET /v1/settings`: every key a study's `settings` takes, and the presets."""

    version: int = Field(description="the version of the defaults new studies are created with")
    keys: list[SettingKey]
    presets: dict[str, dict[str, Any]] = Field(
        description="per preset, the values it sets that differ from the defaults"
    )


class Predictions(BaseModel):
    """`POST …/predict`'s answer, in the order of the points asked for."""

    predictions: list[Prediction]


class Health(BaseModel):
    """`GET /v1/health`."""

    status: Literal["ok"] = "ok"


class ErrorAnswer(BaseModel):
    """Every error: a sentence a person can act on (and, for 422, the structured errors)."""

    detail: str
    errors: list[dict[str, Any]] | None = None
