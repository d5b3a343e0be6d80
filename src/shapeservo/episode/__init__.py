"""One configured episode: a run configuration turned into a world, a target, a perceiver,
features, a controller and a start, then run by :func:`shapeservo.loop.run_episode`.

- :mod:`.assemble`: :func:`~.assemble.run_configured`, the episode from a ``RunConfig``;
- :mod:`.scenes`: the scenes a disturbance scenario asks for (nominal, perturbed, occluded);
- :mod:`.sensing`: what the loop perceives (image, depth, stereo, perfect);
- :mod:`.explore_cache`: the exploration (initial Jacobian) cached per world and target;
- :mod:`.run`: ``shapeservo run``: one episode into a run folder with its report;
- :mod:`.replay`: a recorded episode (``run --record``) replayed through its perception
  and controller.
"""
