"""Analysis of recorded study data: the paper's tables, figures, results and report.

Modules, in pipeline order:

- :mod:`analysis.loading`: read every participant folder of a study, validated.
- :mod:`analysis.checks`: integrity checks of the event log and the timestamps.
- :mod:`analysis.exclusions`: the explicit, configurable exclusion policy.
- :mod:`analysis.ranking`: Kendall's tau-b per trial and the ranking cells.
- :mod:`analysis.questionnaire`: reverse coding, SIPA, Cronbach's alpha, attention checks.
- :mod:`analysis.anova`: two-way repeated-measures ANOVA with partial eta squared.
- :mod:`analysis.demographics`: the sample description and the freeform answers.
- :mod:`analysis.robustness`: Holm, simple effects, CIs, the mixed model, Wilcoxon.
- :mod:`analysis.trials`, :mod:`analysis.answers`: the analysed trials and questionnaire
  answers, each step returning what it drops and notes.
- :mod:`analysis.pipeline`: the statistics above as one pure function, ``analyse``.
- :mod:`analysis.tables`, :mod:`analysis.apa`, :mod:`analysis.figures`,
  :mod:`analysis.report`: CSV/LaTeX/Markdown tables, APA numbers, figures, report.pdf.
- :mod:`analysis.sentences`: the results paragraphs; :mod:`analysis.sections`: the
  printed tables, ``results.md`` and the report's sections; :mod:`analysis.outputs`:
  ``write_outputs``, writing them all to ``OUT/``.
- :mod:`analysis.published`: the paper's published values, for comparison only.
- :mod:`analysis.cli`, :mod:`analysis.power_cli`: ``xvr analyze`` and ``xvr power``.
- :mod:`analysis.power`: analytic and Monte-Carlo power of the 2x2 within design.
- :mod:`analysis.synthetic`: a synthetic study with a known effect, for tests and benchmarks.
- :mod:`analysis.errors`: the errors, each saying what to do.
"""
