"""The plan contract: what the compiler promises and the runtime trusts.

``costream_plan`` is the small package both sides depend on (neither imports the other):

* :mod:`costream_plan.model` — the typed, strict, frozen :class:`~costream_plan.model.Plan`
  and its stage packets (the JSON Schema ``specs/plan.schema.json`` is generated from it);
* :mod:`costream_plan.io` — canonical JSON, the sha256 seal, safe reading and verification;
* :mod:`costream_plan.se3` / :mod:`costream_plan.quat` — the SE(3)/SO(3) value type and its
  batch quaternion forms (one exp/log);
* :mod:`costream_plan.trajectory` — sampling a stage's stored nominal motion;
* :mod:`costream_plan.grounding` — the anchor's grounding problem and its casadi solver,
  used at compile time and by the runtime's ``reground`` recovery;
* :mod:`costream_plan.signing` — optional Ed25519 signatures over the plan hash.

Nothing heavy is imported here: casadi loads only when a grounding problem is solved.
"""
