"""Documents for people: RESULT.json tables, HTML pages and plotly figures, and the paper's
workflow reproduced as a report."""
