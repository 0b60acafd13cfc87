"""An example pdtorch plugin: the cart-pole swing-up and the ``local_grid`` method.

Installed (``pip install -e examples/cartpole_swingup``), its entry points register
``cartpole_swingup`` in ``pdtorch.systems.REGISTRY`` and ``local_grid`` in
``pdtorch.derivation.REGISTRY`` in every pdtorch process: nothing in pdtorch is edited.
"""
