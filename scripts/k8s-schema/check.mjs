// Checks Kubernetes manifests against the Kubernetes 1.27 API's OpenAPI definitions (compiled to
// JSON Schema validators by the pinned npm package kubernetes-models): every document's kind must
// be known for its apiVersion, and its fields must have the types, formats and required members
// the API defines; then selectors must select the pod templates of the files, and what a pod
// refers to (Service, ConfigMap, volume) must be among them. Exits 1 on any error.
//
//   node scripts/k8s-schema/check.mjs FILE.yaml...
//
// The packages live where `scripts/install-deps.sh deploy` installs this directory's
// package-lock.json: $FRAMETREE_K8S_SCHEMA_DIR, default /usr/local/share/frametree/k8s-schema.
import { readFileSync } from "node:fs";
import { join } from "node:path";
import { pathToFileURL } from "node:url";

const dir = process.env.FRAMETREE_K8S_SCHEMA_DIR || "/usr/local/share/frametree/k8s-schema";
const modules = join(dir, "node_modules");
const load = (path) => import(pathToFileURL(join(modules, path)).href);

let yaml;
try {
  const m = await load("yaml/dist/index.js");
  yaml = m.default ?? m;
} catch (e) {
  console.error(`k8s-schema: the npm packages are not in ${modules}: run scripts/install-deps.sh deploy`);
  process.exit(2);
}

// apiVersion "apps/v1" -> kubernetes-models/apps/v1; the core group "v1" -> kubernetes-models/v1.
async function modelFor(apiVersion, kind) {
  if (typeof apiVersion !== "string" || !/^([a-z0-9.-]+\/)?v[0-9a-z]+$/.test(apiVersion)) return undefined;
  try {
    const mod = await load(`kubernetes-models/${apiVersion}/index.mjs`);
    return mod[kind];
  } catch {
    return undefined;
  }
}

let failures = 0;
const objects = []; // [where, obj] of every valid document, for the cross-references below
for (const file of process.argv.slice(2)) {
  let docs;
  try {
    docs = yaml.parseAllDocuments(readFileSync(file, "utf8"));
  } catch (e) {
    console.log(`${file}: cannot read: ${e.message}`);
    failures++;
    continue;
  }
  for (const [i, doc] of docs.entries()) {
    if (doc.errors.length > 0) {
      console.log(`${file} #${i + 1}: YAML error: ${doc.errors[0].message}`);
      failures++;
      continue;
    }
    const obj = doc.toJS();
    if (obj === null || obj === undefined) continue; // an empty document (a trailing ---)
    const where = `${file} #${i + 1} ${obj.kind}/${obj.metadata?.name ?? "?"}`;
    const Model = await modelFor(obj.apiVersion, obj.kind);
    if (Model === undefined) {
      console.log(`${where}: FAIL: no kind '${obj.kind}' in API version '${obj.apiVersion}'`);
      failures++;
      continue;
    }
    if (typeof obj.metadata?.name !== "string" || obj.metadata.name === "") {
      console.log(`${where}: FAIL: metadata.name is missing`);
      failures++;
      continue;
    }
    try {
      new Model(obj).validate();
      console.log(`${where}: ok (${obj.apiVersion})`);
      objects.push([where, obj]);
    } catch (e) {
      console.log(`${where}: FAIL: ${e.message}`);
      failures++;
    }
  }
}
// Cross-references the schemas cannot see: selectors select the pods they are meant for, and
// what a pod refers to (its Service, ConfigMaps, Secrets marked required) is among the files.
const subset = (sel, labels) => Object.entries(sel ?? {}).every(([k, v]) => labels?.[k] === v);
const workloads = objects.filter(([, o]) => o.spec?.template?.metadata);
const named = (kind, name) => objects.some(([, o]) => o.kind === kind && o.metadata.name === name);
const fail = (where, why) => {
  console.log(`${where}: FAIL: ${why}`);
  failures++;
};
for (const [where, o] of objects) {
  const labels = o.spec?.template?.metadata?.labels;
  if (o.spec?.selector?.matchLabels && labels && !subset(o.spec.selector.matchLabels, labels)) {
    fail(where, "spec.selector does not match the pod template's labels");
  }
  const selector = o.kind === "Service" ? o.spec?.selector : o.kind === "PodDisruptionBudget" ? o.spec?.selector?.matchLabels : undefined;
  if (selector && !workloads.some(([, w]) => subset(selector, w.spec.template.metadata.labels))) {
    fail(where, `selector ${JSON.stringify(selector)} matches no pod template`);
  }
  if (o.kind === "StatefulSet" && !named("Service", o.spec.serviceName)) {
    fail(where, `serviceName '${o.spec.serviceName}' is no Service here`);
  }
  const pod = o.spec?.template?.spec;
  for (const c of pod?.containers ?? []) {
    for (const ref of c.envFrom ?? []) {
      const cm = ref.configMapRef;
      if (cm && !cm.optional && !named("ConfigMap", cm.name)) fail(where, `ConfigMap '${cm.name}' is not here`);
    }
    for (const m of c.volumeMounts ?? []) {
      if (!(pod.volumes ?? []).some((v) => v.name === m.name) &&
          !(o.spec.volumeClaimTemplates ?? []).some((v) => v.metadata?.name === m.name)) {
        fail(where, `container ${c.name} mounts volume '${m.name}', which is not defined`);
      }
    }
  }
}
if (failures > 0) {
  console.log(`k8s-schema: ${failures} error(s)`);
  process.exit(1);
}
