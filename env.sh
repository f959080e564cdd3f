# Source me (bash or zsh):  . ./env.sh
#
# Activates the project's venv and sets what every ROS process of the stack needs:
#   ROS_DOMAIN_ID                    kept if set, else 0
#   ROS_AUTOMATIC_DISCOVERY_RANGE    kept if set, else LOCALHOST (DDS traffic stays on this host);
#                                    set SUBNET before sourcing for a robot + workstation network
#   FASTRTPS_DEFAULT_PROFILES_FILE   config/dds/fastdds_localhost.xml or fastdds_network.xml,
#                                    matching the range (a profile you set yourself is kept)
#   RMW_IMPLEMENTATION               rmw_fastrtps_cpp (the only rmw available as wheels)
#   LD_LIBRARY_PATH, AMENT_PREFIX_PATH  the ROS libraries and ament index inside the venv
#   ROS_PYTHON_CHECK_FIELDS          kept if set, else 1: a message field assigned a value of the wrong
#                                    type raises at once (without it, `pose.orientation.w = 1` or a
#                                    numpy float32 in a float64 field is sent as garbage, silently)
# After this every node starts by name, e.g. `sim_node --help`, `contact_launch config/graphs/demo.yaml`.

if [ -n "${BASH_SOURCE:-}" ]; then
    _contact_env_file="${BASH_SOURCE[0]}"
elif [ -n "${ZSH_VERSION:-}" ]; then
    _contact_env_file="${(%):-%x}"
else
    _contact_env_file="$0"
fi
CONTACT_ROOT="$(cd "$(dirname "$_contact_env_file")" && pwd)"
export CONTACT_ROOT
unset _contact_env_file

if [ ! -x "$CONTACT_ROOT/.venv/bin/python" ]; then
    echo "env.sh: $CONTACT_ROOT/.venv does not exist yet; run 'make setup' first" >&2
    return 1 2>/dev/null || exit 1
fi

VIRTUAL_ENV_DISABLE_PROMPT="${VIRTUAL_ENV_DISABLE_PROMPT:-}" . "$CONTACT_ROOT/.venv/bin/activate"

# Library paths the ros-jazzy wheels' bootstrapper would otherwise set by re-executing Python.
_contact_prepend() {  # _contact_prepend VAR DIR: put DIR first in VAR, once
    eval "_v=\${$1:-}"
    case ":$_v:" in *":$2:"*) ;; *) eval "export $1=\"$2\${_v:+:\$_v}\"" ;; esac
    unset _v
}
for _d in "$VIRTUAL_ENV"/lib/python3.11/site-packages/ros_*.libs; do
    [ -d "$_d" ] && _contact_prepend LD_LIBRARY_PATH "$_d"
done
_contact_prepend LD_LIBRARY_PATH "$VIRTUAL_ENV/lib"
_contact_prepend AMENT_PREFIX_PATH "$VIRTUAL_ENV"
unset _d
unset -f _contact_prepend
export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1

export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-0}"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
case "${FASTRTPS_DEFAULT_PROFILES_FILE:-$CONTACT_ROOT/config/dds/}" in
    "$CONTACT_ROOT"/config/dds/*)  # unset, or one of ours: follow the discovery range
        if [ "$ROS_AUTOMATIC_DISCOVERY_RANGE" = "LOCALHOST" ]; then
            FASTRTPS_DEFAULT_PROFILES_FILE="$CONTACT_ROOT/config/dds/fastdds_localhost.xml"
        else
            FASTRTPS_DEFAULT_PROFILES_FILE="$CONTACT_ROOT/config/dds/fastdds_network.xml"
        fi
        ;;
esac
export FASTRTPS_DEFAULT_PROFILES_FILE
export FASTDDS_DEFAULT_PROFILES_FILE="$FASTRTPS_DEFAULT_PROFILES_FILE"
export ROS_PYTHON_CHECK_FIELDS="${ROS_PYTHON_CHECK_FIELDS:-1}"
