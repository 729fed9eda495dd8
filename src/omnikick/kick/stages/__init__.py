"""The stages of the engine's tick (DESIGN §2, §3), each owning its state, each with one ``step``.

In the order :meth:`omnikick.kick.engine.KickEngine.step` runs them:

- :class:`~omnikick.kick.stages.measurement.Measurement`: sensors → measured CoM and FSR ZMP in G;
- the observer, :class:`omnikick.balance.observer.ComKalmanFilter` (``step``: predict and update);
- the preview controller, :class:`omnikick.balance.preview.PreviewController`, on the plan's
  reference (:class:`omnikick.kick.references.ZmpReferences`);
- :class:`~omnikick.kick.stages.feedback.ComZmpFeedback` and
  :class:`~omnikick.kick.stages.feedback.CapturePointFeedback`: offsets of the CoM target;
- :class:`~omnikick.kick.stages.placement.ComPlacement`: the torso position that puts the CoM
  there (two-link or exact) and both legs' IK;
- :class:`~omnikick.kick.stages.limits.JointLimits`: joint and speed limits;
- :class:`~omnikick.kick.stages.ankle.AnkleZmpControl` and :class:`~omnikick.kick.stages.ankle.GyroDamping`:
  the support ankle's offsets in the command sent;
- before all of them, the foot aids (:mod:`omnikick.kick.stages.foot_aids`) adjust the kick-foot target.
"""
