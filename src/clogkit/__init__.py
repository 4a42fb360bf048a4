"""clogkit: clogging of soft particles in quasi-2D hoppers.

Video analysis of hopper trials, rheometer fits (Hertz, Poisson, friction), a numba
bubble-model simulator of the hopper, synthetic videos for self-validation, and the
clogging statistics that compare experiments with simulations.

The names a notebook needs are here, loaded on first use (as scikit-image does, with
`lazy_loader <https://pypi.org/project/lazy-loader/>`_), so ``import clogkit`` loads
none of numba, Dask, OpenCV or matplotlib:

>>> import clogkit as ck
>>> ck.Hopper(exit_width=1.6, wall_angle_deg=34.0).exit_width
1.6

==================  ==============================================================
videos              :func:`open_video`, :func:`discover_sources`
video analysis      :func:`locate`, :func:`size_summary`, :class:`Detector`,
                    :func:`link`, :func:`analyze_paths`, :class:`AnalyzeOptions`,
                    :func:`run_batch`
geometry            :class:`Hopper`, :class:`PixelFrame`, :func:`find_arch`
simulation          :class:`SimParams`, :func:`run_simulation`, :func:`load_run`,
                    :class:`SweepSpec`, :func:`run_sweep`, :class:`RenderOptions`,
                    :func:`render_frames`, :func:`frame_times`
clogging statistics :func:`pclog_table`, :func:`pclog_from_counts`, :func:`fit_pclog`,
                    :func:`hertz_delta_over_d`, :func:`with_delta_over_d`
rheometer           :func:`read_rheometer`, :func:`read_strain_table`,
                    :func:`detect_layout`, :func:`fit_hertz`, :func:`fit_hertz_table`,
                    :func:`compression_curve`, :func:`hertz_plateau`,
                    :func:`fit_poisson_table`, :func:`fit_friction_table`,
                    :func:`summarize`
figures             :func:`plot_pclog`, :func:`plot_collapse`, :func:`plot_speeds`,
                    :func:`plot_contact_forces`, :func:`plot_hertz_fit`,
                    :func:`plot_plateau`, :func:`plot_poisson_fit`,
                    :func:`plot_friction_fit` (each returns a matplotlib Axes)
tables              :func:`read_table`, :func:`write_table`
review              :func:`read_trials` (trials with their corrections),
                    :func:`add_corrections`, :func:`read_corrections`,
                    :func:`apply_corrections`, :func:`write_report`
sample data         :mod:`clogkit.data` (``ck.data.video_path("hydrogel_clogged")``)
==================  ==============================================================

Every subpackage (``ck.vision``, ``ck.sim``, ``ck.analysis``, ...) is reachable the same
way; the full API lives in the modules named in each function's documentation.
"""

import lazy_loader as _lazy

from clogkit._version import __version__
from clogkit.errors import ClogkitError

#: Module (relative to clogkit) -> the public names it defines (one place per concept).
_NAMES = {
    "io.video": ["open_video", "discover_sources"],
    "vision.detect": ["locate", "Detector", "size_summary"],
    "vision.track": ["link"],
    "vision.analyze": ["analyze_paths", "AnalyzeOptions", "run_batch"],
    "hopper": ["Hopper", "PixelFrame"],
    "arch": ["find_arch"],
    "sim.model": ["SimParams"],
    "sim.run": ["run_simulation", "load_run"],
    "sim.sweep": ["SweepSpec", "run_sweep"],
    "sim.render": ["RenderOptions", "render_frames", "frame_times"],
    "analysis.pclog": ["pclog_table", "pclog_from_counts", "fit_pclog"],
    "analysis.plots": ["plot_pclog", "plot_collapse", "plot_speeds", "plot_contact_forces"],
    "analysis.softness": ["hertz_delta_over_d", "with_delta_over_d"],
    "io.rheometer": ["read_rheometer", "read_strain_table", "detect_layout"],
    "rheo.hertz": ["fit_hertz", "fit_hertz_table", "compression_curve", "hertz_plateau"],
    "rheo.plots": ["plot_hertz_fit", "plot_plateau", "plot_poisson_fit", "plot_friction_fit"],
    "rheo.poisson": ["fit_poisson_table"],
    "rheo.friction": ["fit_friction_table"],
    "rheo.repeats": ["summarize"],
    "tables": ["read_table", "write_table"],
    "corrections": ["read_trials", "read_corrections", "apply_corrections", "add_corrections"],
    "report": ["write_report"],
}

#: Subpackages and modules reachable as ``ck.<name>``.
_SUBMODULES = [
    "analysis",
    "arch",
    "artificial",
    "corrections",
    "data",
    "demo",
    "errors",
    "hopper",
    "io",
    "parallel",
    "progress",
    "report",
    "rheo",
    "sim",
    "tables",
    "units",
    "validate",
    "vision",
]

__getattr__, __dir__, _lazy_all = _lazy.attach(
    __name__, submodules=_SUBMODULES, submod_attrs=_NAMES
)
__all__ = ["ClogkitError", "__version__", *_lazy_all]
