"""Report tables and figures (matplotlib on Agg; an edge package the core never imports)."""
