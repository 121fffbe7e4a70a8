"""Analyses of learning artefacts, above the learning layer: the transfer figures
(:mod:`~pilotclone.analysis.transfer_plots`), a policy's input sensitivities
(:mod:`~pilotclone.analysis.sensitivity`) and the comparison of trained models
(:mod:`~pilotclone.analysis.compare_models`). Closed-loop evaluation of pilots, which the
learning loop itself uses, stays below it in :mod:`pilotclone.evaluate`."""
