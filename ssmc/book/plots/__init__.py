"""The figures of the book's chapters (the library's general plots are :mod:`ssmc.general_plots`).

* :mod:`~ssmc.book.plots.construction_figures` -- Figures 1-3 and the set primitives of
  chapters 1-5;
* :mod:`~ssmc.book.plots.example_figures` -- Figures 4-7 (Examples 2 and 3);
* :mod:`~ssmc.book.plots.errata_figures` -- the errata chapter's figure (eq. (14) with +k and -k);
* :mod:`~ssmc.book.plots.map_figures` -- the safety maps of chapter 9;
* :mod:`~ssmc.book.plots.robustness_figures` -- chapters 10 and 11.

Every function returns a pyplot-free :class:`matplotlib.figure.Figure`; nothing here simulates.
"""
