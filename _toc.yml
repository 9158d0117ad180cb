# Table of contents (sphinx-external-toc format).
# Chapters live in book/; add new ones under `chapters:` (paths without extension).
format: jb-book
root: book/intro
chapters:
  - file: book/01_introduction
  - file: book/02_problem
  - file: book/03_energy
  - file: book/04_manifold
  - file: book/05_robust
  - file: book/06_example2
  - file: book/07_example3
  - file: book/08_errata
  - file: book/09_maps
  - file: book/10_robustness
  - file: book/11_own_system
  - file: book/references
