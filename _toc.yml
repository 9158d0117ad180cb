# Table of contents (sphinx-external-toc format).
# Chapters live in book/; add new ones under `chapters:` (paths without extension).
format: jb-book
root: book/intro
chapters:
  - file: book/06_example2
  - file: book/07_example3
  - file: book/08_errata
  - file: book/references
