# Shared by the peers' setup.sh (sourced, after they set PY to the Python to install for).

have() {  # have MODULE: the module imports
    "$PY" -c "import $1" >/dev/null 2>&1
}

# pip_install WHO PACKAGE...: installs the packages with $PY's pip, reporting as WHO;
# exits 1 if pip fails.
pip_install() {
    local who=$1
    shift
    # --user unless inside a virtual environment (where --user is refused)
    local user_flag=--user
    if "$PY" -c 'import sys; sys.exit(0 if sys.prefix != sys.base_prefix else 1)'; then
        user_flag=
    fi
    echo "$who: installing $* with $PY -m pip install $user_flag"
    if ! "$PY" -m pip install $user_flag --quiet "$@"; then
        echo "$who: pip install of $* failed (is PyPI reachable? is pip >= 21?)" >&2
        exit 1
    fi
}
