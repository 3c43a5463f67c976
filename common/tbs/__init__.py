"""The TBS command language of the paper's Fig. 2: AST, parser and helpful errors."""
