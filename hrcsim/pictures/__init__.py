"""Pictures of episodes: Gantt charts and belief plots (``timeline``) and MuJoCo renderings of
the room replayed from an action log (``render``).

May import: ``hrcsim.model``, ``hrcsim.dynamics``, ``hrcsim.run``; never the app or CLI wings.
"""
