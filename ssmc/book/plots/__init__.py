"""The figures of the book's chapters (the library's general plots are :mod:`ssmc.general_plots`).

One module per part of the book, named after it; every function returns a pyplot-free
:class:`matplotlib.figure.Figure` and nothing here simulates.
"""
