#!/usr/bin/env bash
# Makes a lab's certificate authority and one credentials directory per host, for --credentials DIR.
#
#   deploy/make-certs.sh [--usrpwd] OUT_DIR [ROLE=]HOST...
#
# HOST is the name or IP address the others use to reach that machine (a coordinator's or
# router's certificate must carry the name the workers connect to; every certificate also
# carries localhost and 127.0.0.1, for the coordinator's own local workers). ROLE is
# `coordinator`, `router` or `worker` (the default): the certificate's common name is
# `gge-ROLE`, which the access-control rules of deploy/zenohd-tls.json5 name (a worker's
# certificate may not ask workers for evaluations). Writes
#   OUT_DIR/ca.pem, OUT_DIR/ca-key.pem   the lab's CA (keep ca-key.pem on this machine only)
#   OUT_DIR/HOST/{ca.pem,cert.pem,key.pem} what HOST needs: copy the directory there
#   OUT_DIR/HOST/usrpwd                   with --usrpwd: one USER:PASSWORD line shared by the lab
# Running it again with the same OUT_DIR reuses the CA (and the usrpwd line): it adds hosts.
set -euo pipefail
usrpwd=0
if [ "${1:-}" = "--usrpwd" ]; then usrpwd=1; shift; fi
if [ $# -lt 2 ]; then
  echo "usage: $0 [--usrpwd] OUT_DIR [coordinator=|router=|worker=]HOST..." >&2
  exit 2
fi
command -v openssl > /dev/null || { echo "$0: openssl is needed" >&2; exit 1; }
out=$1
shift
days=${GGE_CERT_DAYS:-825}
mkdir -p "$out"
umask 077
if [ ! -f "$out/ca.pem" ]; then
  openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -days "$days" \
    -keyout "$out/ca-key.pem" -out "$out/ca.pem" -subj "/CN=GGE lab CA" \
    -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
    2> /dev/null
  echo "made the lab's CA: $out/ca.pem"
fi
if [ "$usrpwd" = 1 ] && [ ! -f "$out/usrpwd" ]; then
  echo "gge:$(openssl rand -hex 24)" > "$out/usrpwd"
fi
for arg in "$@"; do
  role=worker host=$arg
  if [[ $arg == *=* ]]; then role=${arg%%=*} host=${arg#*=}; fi
  case $role in
    coordinator | router | worker) ;;
    *) echo "$0: unknown role '$role' in '$arg' (coordinator, router or worker)" >&2; exit 2 ;;
  esac
  dir="$out/$host"
  mkdir -p "$dir"
  if [[ $host =~ ^[0-9.]+$ || $host == *:* ]]; then san="IP:$host"; else san="DNS:$host"; fi
  ext=$(mktemp)
  printf '%s\n' "basicConstraints=CA:FALSE" "keyUsage=critical,digitalSignature" \
    "extendedKeyUsage=serverAuth,clientAuth" \
    "subjectAltName=$san,DNS:localhost,IP:127.0.0.1" > "$ext"
  openssl req -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -keyout "$dir/key.pem" \
    -out "$dir/req.csr" -subj "/CN=gge-$role" 2> /dev/null
  openssl x509 -req -in "$dir/req.csr" -CA "$out/ca.pem" -CAkey "$out/ca-key.pem" \
    -CAcreateserial -days "$days" -extfile "$ext" -out "$dir/cert.pem" 2> /dev/null
  rm -f "$dir/req.csr" "$ext"
  cp "$out/ca.pem" "$dir/ca.pem"
  if [ -f "$out/usrpwd" ]; then cp "$out/usrpwd" "$dir/usrpwd"; fi
  openssl verify -CAfile "$out/ca.pem" "$dir/cert.pem" > /dev/null
  echo "made $dir (CN=gge-$role, $san)"
done
