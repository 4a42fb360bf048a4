"""Bubble-model simulation of soft droplets draining from a 2D hopper.

:mod:`clogkit.sim.model` holds the parameters (:class:`~clogkit.sim.model.SimParams`),
:mod:`clogkit.sim.kernels` the numba kernels, :mod:`clogkit.sim.run` the protocol and the
outputs (:func:`~clogkit.sim.run.run_simulation`, :func:`~clogkit.sim.run.load_run`) and
:mod:`clogkit.sim.reference` a naive NumPy version of the forces used to check the kernel.
Nothing is imported here, so ``import clogkit.sim.sweep`` stays light.
"""
