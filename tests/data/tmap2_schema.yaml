# The constraints of the tmap2 topological map format, as the LCAS topological_navigation stack publishes them
# (its JSON schema, draft-07: LCAS/topological_navigation, topological_navigation/config/tmap-schema.yaml),
# restated here for jsonschema so that tests/io/test_graph_export.py can validate vtslam's tmap2 export offline.
$schema: http://json-schema.org/draft-07/schema#
title: tmap2 topological map (constraints of the published schema)
type: object
required: [meta, metric_map, name, nodes, pointset]
properties:
  meta:
    type: object
    required: [last_updated]
    properties:
      last_updated: {type: string, pattern: "^[0-9]{4}-[0-9]{2}-[0-9]{2}_[0-9]{2}-[0-9]{2}-[0-9]{2}$"}
  metric_map: {type: string}
  name: {type: string}
  pointset: {type: string}
  nodes:
    type: array
    items: {$ref: "#/definitions/entry"}
definitions:
  entry:
    type: object
    required: [meta, node]
    properties:
      meta:
        type: object
        required: [map, node, pointset]
        properties:
          map: {type: string}
          node: {type: string}
          pointset: {type: string}
      node:
        type: object
        required: [edges, name, parent_frame]
        properties:
          name: {type: string}
          parent_frame: {type: string}
          properties: {type: object}
          edges:
            type: array
            items:
              type: object
              required: [edge_id, node]
              properties:
                edge_id: {type: string}
                node: {type: string}
                properties: {type: object}
