"""One thin script per DVC stage: parse paths, load params, call the library, write outputs.

Only this docstring: every stage imports the package, so code here would be a dependency of all of
them. What several stages share lives in stages/common.py."""
