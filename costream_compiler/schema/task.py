"""The task file: instruction, platform, scene (inline or a path), stages or a template."""

from typing import Annotated, Any, Literal

from pydantic import Field, model_validator

from costream_compiler.schema.bounds import MAX_STAGES
from costream_compiler.schema.common import Identifier, StrictModel
from costream_compiler.schema.scene import Scene
from costream_compiler.schema.stage import Stage

PlatformId = Literal["franka_panda", "franka_fr3"]


class TemplateCall(StrictModel):
    """Expand a stage template from ``templates/`` instead of writing stages out.

    A task may give a list of calls: their expansions run one after the other (an assembly:
    place the CPU, insert the RAM, install the GPU, each written as its template with only
    the objects changing). Each call's stage names then get a ``prefix`` (default: the
    call's ``object`` parameter), so that ``cpu_grasp`` and ``ram_grasp`` stay apart."""

    name: Identifier = Field(description="the template's name (templates/<name>.yaml.j2)")
    params: dict[str, Any] = Field(
        default_factory=dict, description="its parameters, by name (the template reference)"
    )
    prefix: Identifier | None = Field(
        None, description="prepended to the expansion's stage names as '<prefix>_<name>'"
    )


class LintConfig(StrictModel):
    """Per-file lint suppressions (rule IDs, e.g. ``CS106``)."""

    ignore: list[Annotated[str, Field(pattern=r"^CS\d{3}$")]] = Field(
        default_factory=list, description="lint rules not to report for this file"
    )


class TaskFile(StrictModel):
    """One task: what to do, on which platform, in which scene, as which stages."""

    instruction: Annotated[str, Field(min_length=1, max_length=2000)] = Field(
        description="what to do, in words (the plan and the reports carry it)"
    )
    platform: PlatformId = Field(
        description="the robot whose calibration resolves the profiles "
        "(profiles/platforms/<platform>.yaml)"
    )
    scene: Scene | Annotated[str, Field(min_length=1, max_length=256)] = Field(
        description="the Scene Summary, inline or a file path relative to the task file"
    )
    stages: Annotated[list[Stage], Field(max_length=MAX_STAGES)] | None = Field(
        None, description="the stages, in order (give stages or template, not both)"
    )
    template: (
        TemplateCall | Annotated[list[TemplateCall], Field(min_length=1, max_length=12)] | None
    ) = Field(None, description="one stage template call, or a list run one after the other")
    lint: LintConfig = Field(default_factory=LintConfig, description="lint settings for this file")
    #: overrides of the platform's evaluation profile for ``costream eval`` (same shape as
    #: ``profiles/evaluation/<platform>.yaml``; checked by ``costream eval``, not compiled)
    evaluation: dict[str, Any] | None = Field(
        None,
        description="overrides of the platform's evaluation profile for costream eval (the "
        "shape of profiles/evaluation/<platform>.yaml)",
    )

    @model_validator(mode="after")
    def _stages_or_template(self) -> "TaskFile":
        if (self.stages is None) == (self.template is None):
            raise ValueError("give exactly one of 'stages' or 'template'")
        if self.stages is not None and not self.stages:
            raise ValueError("'stages' is empty; a task needs at least one stage")
        return self


class ResolvedTask(StrictModel):
    """A task after the scene file is read and any template expanded (what compiles)."""

    instruction: str
    platform: PlatformId
    scene: Scene
    stages: Annotated[list[Stage], Field(min_length=1, max_length=MAX_STAGES)]
    lint: LintConfig = Field(default_factory=LintConfig)
