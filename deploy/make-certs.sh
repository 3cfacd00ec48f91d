#!/usr/bin/env bash
# Makes a cluster's credentials in DIR (default deploy/secrets): a CA, one certificate per
# service name signed by it (server and client use, so the same file serves mutual TLS), and
# the cluster, admin and evaluator tokens (32 random bytes, hex). Existing files are kept: run it again
# to add names. Needs openssl.
#
#   deploy/make-certs.sh [DIR] [NAME...]     default names: replay learner actor evaluator
#
# Each certificate carries its name, localhost, 127.0.0.1 and ::1 as subject alternative
# names. Keys are mode 0600; the tokens too. See docs/SECURITY.md.
set -euo pipefail
dir=${1:-"$(dirname "$0")/secrets"}
shift || true
names=("$@")
[ ${#names[@]} -gt 0 ] || names=(replay learner actor evaluator)
mkdir -p "$dir"
cd "$dir"
umask 077

if [ ! -s ca.key ]; then
  openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out ca.key 2>/dev/null
  openssl req -x509 -new -key ca.key -sha256 -days 3650 -subj "/CN=tgpo cluster CA" \
    -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
    -out ca.pem 2>/dev/null
  echo "made CA: $dir/ca.pem"
fi

for n in "${names[@]}"; do
  [ -s "$n.pem" ] && continue
  openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$n.key" 2>/dev/null
  openssl req -new -key "$n.key" -subj "/CN=$n" -out "$n.csr" 2>/dev/null
  cat > "$n.ext" <<EOF
basicConstraints=critical,CA:FALSE
keyUsage=critical,digitalSignature
extendedKeyUsage=serverAuth,clientAuth
subjectAltName=DNS:$n,DNS:localhost,IP:127.0.0.1,IP:::1
EOF
  openssl x509 -req -in "$n.csr" -CA ca.pem -CAkey ca.key -CAcreateserial -days 825 -sha256 \
    -extfile "$n.ext" -out "$n.pem" 2>/dev/null
  rm -f "$n.csr" "$n.ext"
  echo "made certificate: $dir/$n.pem ($n, localhost, 127.0.0.1)"
done

for t in token admin-token evaluator-token; do
  if [ ! -s "$t" ]; then
    openssl rand -hex 32 > "$t"
    echo "made $t: $dir/$t"
  fi
done
# Containers run as other users: the certificates are world-readable, keys and tokens stay
# 0600 but readable by the group the compose file gives (see deploy/compose.yaml).
chmod 0644 ca.pem ./*.pem
chmod 0640 ./*.key token admin-token evaluator-token
