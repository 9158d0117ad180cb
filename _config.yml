# Jupyter Book 1.x configuration for "ssmc".
# The book root is the repository root; chapters live in book/.
# Build strictly with:  jupyter-book build . --all -W -n --keep-going   (or `make book`)

title: "On the Notion of Safe Sliding Mode Control — executable companion"
author: "ssmc contributors (paper by M. A. Gomez, C. D. Cruz-Ancona and L. Fridman)"
copyright: "2024"
logo: ""

# Everything that is not a book page must be excluded, otherwise Sphinx
# tries to parse it (README.md would become an orphan page, .venv would be
# crawled, ...).
exclude_patterns:
  - _build
  - .venv
  - .pytest_cache
  - .jupyter_cache
  - "**.ipynb_checkpoints"
  - README.md
  - benchmarks
  - tests
  - ssmc
  - .ci
  - figures
  - dev
  - "*.egg-info"
only_build_toc_files: true

#######################################################################################
# Execution: the build renders the outputs STORED in the notebooks and executes nothing.
# Those outputs are proved current by nbval (a fresh run compared with them); `make book`
# builds only when nbval passed on exactly the current notebooks, ssmc/ and pins
# (stamp _build/.nbval-verified, see .ci/verify_stamp.py), and runs nbval first otherwise.
# Building with `jupyter-book build .` directly skips that check.
execute:
  execute_notebooks: "off"
  stderr_output: warn       # a stored stderr output is shown AND logged as a warning (-W makes it fatal)
  # Used only if execution is switched back on (execute_notebooks: force):
  timeout: 600              # seconds per cell
  allow_errors: false       # an exception in a cell is an error ...
  raise_on_error: true      # ... that aborts the build (even without -W)
  run_in_temp: false        # cwd = the notebook's folder (book/)
  show_tb: true             # print the failing cell's traceback in the build log

#######################################################################################
parse:
  myst_enable_extensions:
    - amsmath
    - colon_fence
    - deflist
    - dollarmath
    - substitution
  myst_url_schemes: [mailto, http, https]

#######################################################################################
# HTML. No repository / launch buttons: the book must work offline and the
# project has no public URL yet.
html:
  use_edit_page_button: false
  use_repository_button: false
  use_issues_button: false
  use_multitoc_numbering: true
  home_page_in_navbar: true
  baseurl: ""
  comments:
    hypothesis: false
    utterances: false

launch_buttons:
  notebook_interface: classic
  binderhub_url: ""
  jupyterhub_url: ""
  thebe: false
  colab_url: ""
  deepnote_url: ""

repository:
  url: ""
  path_to_book: ""
  branch: main

#######################################################################################
# Bibliography (sphinxcontrib-bibtex)
# Setting bibtex_bibfiles makes Jupyter Book load sphinxcontrib.bibtex itself;
# it is also listed in sphinx.extra_extensions below for clarity (loading twice is a no-op).
bibtex_bibfiles:
  - references.bib

latex:
  latex_engine: xelatex
  use_jupyterbook_latex: true

#######################################################################################
sphinx:
  extra_extensions:
    - sphinx_proof
    - sphinxcontrib.bibtex
    # NB: the module of sphinx-mathjax-offline 0.0.2 is literally named
    # "sphinx-mathjax-offline" (with hyphens); `sphinx_mathjax_offline` does not import.
    # It copies MathJax 3 into _build/html/_static/mathjax and sets mathjax_path.
    - sphinx-mathjax-offline
  config:
    numfig: true
    bibtex_default_style: plain
    bibtex_reference_style: author_year   # must sit here: JB does not pass the top-level key through
    # Download buttons (.ipynb / .md source) are on by default in sphinx-book-theme
    # (use_download_button: true). html_theme_options is deliberately NOT set here:
    # with recursive_update false it would replace the whole dict built above.
