"""The one adapter to Lava (lava-nc and lava-dl): the only package that imports them.

- :mod:`.env`: ``prepare_lava()``, called before Lava's first import.
- :mod:`.run`: ``run_netx``, a netx file on ``Loihi2SimCfg(select_tag="fixed_pt")`` with every
  layer's u, v and spikes recorded through :mod:`.recorders`; the runtime is always stopped.
- :mod:`.smoke`: the small conv + LIF network that ``snn-deploy doctor`` runs.

Nothing here is imported at module level by the rest of snn-deploy: ``verify``, the runtime's
``lava`` backend and ``doctor`` import it when they run.
"""
