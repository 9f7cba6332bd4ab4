"""Resources: the dart_drake package map (package.xml) and model files."""
