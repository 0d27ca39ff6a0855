#!/usr/bin/env bash
# Make the certificate authority and the per-host certificates for Zenoh over mutual TLS.
#
#   scripts/make_certs.sh [OUT_DIR] [HOST=ADDR[,ADDR...]]...
#
# OUT_DIR defaults to $HCNAV_CERT_DIR, else deploy/secure/certs/ (git-ignored). It receives
#   ca.pem                      the CA certificate (every host needs it)
#   ca.key                      the CA private key (keep it off the robot; needed only to sign)
#   <host>.pem, <host>.key      one certificate and key per host: robot_host, perception_host,
#                               planning_host, operator, ros2_gateway; CN = the host name
# A host's subjectAltName lists its addresses (IP or DNS name), by default 127.0.0.1 and localhost.
# Give the lab addresses as arguments (robot_host=10.10.0.1) or in HCNAV_ADDR_<HOST>
# (HCNAV_ADDR_ROBOT_HOST=10.10.0.1); arguments win. HCNAV_CERT_DAYS sets the host certificates'
# validity (default 365 days; the CA gets 10 years).
#
# Idempotent: an existing CA is kept; a host certificate is kept while it is signed by that CA,
# has the requested addresses and is valid for 30 more days, and is remade otherwise.
set -euo pipefail
umask 077

die() { echo "make_certs: $*" >&2; exit 2; }
command -v openssl >/dev/null || die "openssl not found (Debian/Ubuntu: apt-get install openssl)"

HOSTS=(robot_host perception_host planning_host operator ros2_gateway)
REPO="$(cd "$(dirname "$0")/.." && pwd)"
DAYS="${HCNAV_CERT_DAYS:-365}"
RENEW_S=$((30 * 86400))
[[ "$DAYS" =~ ^[1-9][0-9]*$ ]] || die "HCNAV_CERT_DAYS must be a positive integer, got '$DAYS'"

OUT=""
declare -A ADDRS=()
for arg in "$@"; do
  if [[ "$arg" == *=* ]]; then
    host="${arg%%=*}"
    [[ " ${HOSTS[*]} " == *" $host "* ]] || die "unknown host '$host' in '$arg' (hosts: ${HOSTS[*]})"
    ADDRS[$host]="${arg#*=}"
  elif [[ -z "$OUT" ]]; then
    OUT="$arg"
  else
    die "unexpected argument '$arg' (usage: make_certs.sh [OUT_DIR] [HOST=ADDR[,ADDR...]]...)"
  fi
done
OUT="${OUT:-${HCNAV_CERT_DIR:-$REPO/deploy/secure/certs}}"
mkdir -p "$OUT"

# subjectAltName for a comma-separated address list: IPv4/IPv6 literals as IP, the rest as DNS.
san_for() {
  local list="$1" out="" addr
  IFS=',' read -ra parts <<< "$list"
  for addr in "${parts[@]}"; do
    addr="${addr//[[:space:]]/}"
    [[ -n "$addr" ]] || continue
    [[ "$addr" =~ ^[A-Za-z0-9.:-]+$ ]] || die "bad address '$addr'"
    if [[ "$addr" =~ ^[0-9]+(\.[0-9]+){3}$ || "$addr" == *:* ]]; then
      out+="${out:+,}IP:$addr"
    else
      out+="${out:+,}DNS:$addr"
    fi
  done
  [[ -n "$out" ]] || die "empty address list '$list'"
  echo "$out"
}

# The SAN of an existing certificate in the same "IP:a,DNS:b" form, or nothing.
san_of() {
  openssl x509 -in "$1" -noout -ext subjectAltName 2>/dev/null | tail -n +2 \
    | sed -e 's/IP Address:/IP:/g' -e 's/[[:space:]]//g'
}

if [[ ! -s "$OUT/ca.key" || ! -s "$OUT/ca.pem" ]]; then
  echo "make_certs: new CA in $OUT"
  openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$OUT/ca.key" 2>/dev/null
  openssl req -x509 -new -key "$OUT/ca.key" -subj "/O=hcnav/CN=hcnav-ca" -days 3650 -sha256 \
    -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
    -addext "subjectKeyIdentifier=hash" -out "$OUT/ca.pem"
fi

for host in "${HOSTS[@]}"; do
  env_name="HCNAV_ADDR_${host^^}"
  san="$(san_for "${ADDRS[$host]:-${!env_name:-127.0.0.1,localhost}}")"
  pem="$OUT/$host.pem" key="$OUT/$host.key"
  if [[ -s "$pem" && -s "$key" ]] \
      && openssl verify -CAfile "$OUT/ca.pem" "$pem" >/dev/null 2>&1 \
      && openssl x509 -in "$pem" -noout -checkend "$RENEW_S" >/dev/null \
      && [[ "$(san_of "$pem")" == "$san" ]]; then
    echo "make_certs: $host: kept ($san)"
    continue
  fi
  echo "make_certs: $host: new certificate ($san)"
  ext="$(mktemp)"
  csr="$(mktemp)"
  trap 'rm -f "$ext" "$csr"' EXIT
  cat > "$ext" <<EOF
basicConstraints = critical,CA:FALSE
keyUsage = critical,digitalSignature
extendedKeyUsage = serverAuth,clientAuth
subjectAltName = $san
subjectKeyIdentifier = hash
authorityKeyIdentifier = keyid
EOF
  openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$key" 2>/dev/null
  openssl req -new -key "$key" -subj "/O=hcnav/CN=$host" -out "$csr"
  openssl x509 -req -in "$csr" -CA "$OUT/ca.pem" -CAkey "$OUT/ca.key" -CAcreateserial -days "$DAYS" \
    -sha256 -extfile "$ext" -out "$pem" 2>/dev/null
  rm -f "$ext" "$csr"
done
rm -f "$OUT/ca.srl"
chmod 600 "$OUT"/*.key
chmod 644 "$OUT"/*.pem
echo "make_certs: done: $OUT"
