"""The applications on top of the library: what ``handover-drake`` runs.

- :mod:`~handover_drake.apps.experiments`: the experiments of section 4 (Table 1, Fig. 5,
  the mirroring test of section 3.2, moving targets on real handovers, simulated cases),
  whose figures :mod:`~handover_drake.apps.experiment_figures` makes;
- :mod:`~handover_drake.apps.train`: ``handover-drake train``, a model from data or a preset;
- :mod:`~handover_drake.apps.report`: ``handover-drake report``, one HTML page of them all;
- :mod:`~handover_drake.apps.sweep`: Monte-Carlo sweeps of simulated handovers;
- :mod:`~handover_drake.apps.hardware_commands`: the arguments of the hardware commands.

Nothing below this package imports it (``tests/test_layers.py``).
"""
