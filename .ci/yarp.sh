#!/usr/bin/env bash
# Builds the real YARP 3.5 (yarpserver, yarp, yarpdev with fakeFrameGrabber, yarpdatadumper,
# yarpdataplayer-console) that the
# interoperability tests run against, from the yarp-middleware==3.5.0 source package, into a
# prefix outside the checkout so that a machine builds it once. Prints the prefix last.
#
#   .ci/yarp.sh            # build (or reuse) $MIMIC_YARP_PREFIX, default /opt/mimic/yarp-3.5.0
set -euo pipefail

prefix=${MIMIC_YARP_PREFIX:-/opt/mimic/yarp-3.5.0}
stamp="$prefix/.mimic-built"
if [ -f "$stamp" ] && [ -x "$prefix/bin/yarpserver" ] && [ -x "$prefix/bin/yarpdev" ] && [ -x "$prefix/bin/yarpdatadumper" ] && [ -x "$prefix/bin/yarpdataplayer-console" ]; then
  echo "$prefix"
  exit 0
fi

log() { echo ".ci/yarp.sh: $*" >&2; }
# Qt 5: YARP 3.5 builds yarpdataplayer-console only beside the Qt player, which needs these
packages="cmake ycm-cmake-modules g++ make qtbase5-dev qtdeclarative5-dev qtmultimedia5-dev"
# shellcheck disable=SC2086
if ! command -v cmake >/dev/null 2>&1 || ! dpkg -s $packages >/dev/null 2>&1; then
  log "installing $packages"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq >&2
  # shellcheck disable=SC2086
  apt-get install -y -qq $packages >&2
fi

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
log "fetching the yarp-middleware 3.5.0 source package"
python3 -m pip download --quiet --no-deps --no-binary yarp-middleware --dest "$work" yarp-middleware==3.5.0 >&2
tar -xzf "$work"/yarp*middleware-3.5.0.tar.gz -C "$work"
src=$(find "$work" -maxdepth 3 -name CMakeLists.txt -path '*3.5.0*' -printf '%h\n' | sort | head -n 1)
[ -n "$src" ] || { log "no CMakeLists.txt in the source package"; exit 1; }

log "building YARP from $src into $prefix (about 5 minutes on 2 cores)"
includes="-include utility -include cstdint -include limits -include iterator -include algorithm \
-include functional -include memory -include string -include stdexcept -include cstring"
# Only what the tests run: the name server, the companion, yarpdev with the fake grabber,
# yarpdatadumper and yarpdataplayer (of the GUIs, only the player).
# Every other device and plugin is switched off, which halves the build.
off=""
for dev in AudioPlayerWrapper AudioRecorderWrapper JoypadControlClient JoypadControlServer RGBDSensorClient RGBDSensorWrapper Rangefinder2DWrapper analogServer analogsensorclient audioFromFileDevice audioToFileDevice batteryClient batteryWrapper controlBoard_nws_ros controlBoard_nws_yarp controlboardremapper controlboardwrapper2 frameGrabberCropper frameGrabber_nwc_yarp frameGrabber_nws_ros frameGrabber_nws_yarp group inertial multipleanalogsensorsclient multipleanalogsensorsremapper multipleanalogsensorsserver pipe rangefinder2D_nws_ros rangefinder2D_nws_yarp remote_controlboard remote_grabber remotecontrolboardremapper rgbdSensor_nws_ros rgbdSensor_nws_yarp rgbdToPointCloudSensor_nws_ros robotDescriptionClient robotDescriptionServer serial virtualAnalogServer; do
  off="$off -DENABLE_yarpmod_$dev=OFF"
done
# shellcheck disable=SC2086
cmake -S "$src" -B "$work/build" -DCMAKE_BUILD_TYPE=Release -DCMAKE_INSTALL_PREFIX="$prefix" \
  -DSKIP_ACE=ON -DYARP_COMPILE_BINDINGS=OFF -DYARP_COMPILE_GUIS=ON -DYARP_COMPILE_yarpdataplayer=ON \
  -DYARP_COMPILE_yarpview=OFF -DYARP_COMPILE_yarpmanager=OFF -DYARP_COMPILE_yarplogger=OFF -DYARP_COMPILE_yarpscope=OFF \
  -DYARP_COMPILE_yarpmotorgui=OFF -DYARP_COMPILE_yarpbatterygui=OFF -DYARP_COMPILE_yarpmobilebasegui=OFF \
  -DYARP_COMPILE_yarplaserscannergui=OFF -DYARP_COMPILE_yarpviz=OFF -DYARP_COMPILE_TESTS=OFF \
  -DYARP_COMPILE_CARRIER_PLUGINS=OFF -DYARP_COMPILE_PORTMONITOR_PLUGINS=OFF \
  -DYARP_COMPILE_libYARP_robotinterface=OFF -DYARP_COMPILE_yarprobotinterface=OFF \
  -DYARP_COMPILE_yarpdatadumper=ON -DYARP_COMPILE_yarpmanager-console=OFF \
  -DYARP_USE_OpenGL=OFF -DYARP_USE_JPEG=OFF -DYARP_USE_PNG=OFF \
  -DENABLE_yarpmod_fakeFrameGrabber=ON -DENABLE_yarpmod_grabberDual=ON $off \
  -DCMAKE_CXX_FLAGS="$includes" >&2
cmake --build "$work/build" --parallel "$(nproc)" >&2
cmake --install "$work/build" >&2
for tool in yarpserver yarp yarpdev yarpdatadumper yarpdataplayer-console; do
  [ -x "$prefix/bin/$tool" ] || { log "the build did not produce $tool"; exit 1; }
done
touch "$stamp"
echo "$prefix"
