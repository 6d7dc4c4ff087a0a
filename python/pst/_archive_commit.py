"""The commit of a `git archive` of pst (`.gitattributes` marks this file `export-subst`, so
git writes the commit into the string below when it exports the tree); in a checkout or a
wheel the placeholder stays, and `pst.provenance.git_commit` asks git, else the commit the
native extension was built from, else says `unknown`."""

COMMIT = "$Format:%H$"
